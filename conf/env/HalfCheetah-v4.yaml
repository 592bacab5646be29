# MuJoCo HalfCheetah-v4 (gymnasium). State the env version beside every result.
name: HalfCheetah-v4
