# MuJoCo Walker2d-v4 (gymnasium). State the env version beside every result.
name: Walker2d-v4
