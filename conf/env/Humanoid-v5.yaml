# MuJoCo Humanoid-v5 (gymnasium's recommended version). State the env version beside every result.
# N = 17: 131,072 vertices; EAR needs algo.search=auto (or sign).
# v4 -> v5: the healthy reward is paid only while healthy (the terminal step differs); same model and frame skip.
name: Humanoid-v5
