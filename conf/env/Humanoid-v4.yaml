# MuJoCo Humanoid-v4 (gymnasium). State the env version beside every result.
name: Humanoid-v4
