# MuJoCo Humanoid-v4 (gymnasium). State the env version beside every result.
# N = 17: 131,072 vertices; EAR needs algo.search=auto (or sign).
name: Humanoid-v4
