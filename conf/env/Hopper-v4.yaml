# MuJoCo Hopper-v4 (gymnasium). State the env version beside every result.
name: Hopper-v4
