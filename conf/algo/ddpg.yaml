# Nominal DDPG: trains with alpha = 0 (no adversary); evaluated against the vertex attack at `alpha`.
name: ddpg
