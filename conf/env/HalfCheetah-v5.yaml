# MuJoCo HalfCheetah-v5 (gymnasium's recommended version). State the env version beside every result.
# v4 -> v5: the healthy reward is paid only while healthy (the terminal step differs); same model and frame skip.
name: HalfCheetah-v5
