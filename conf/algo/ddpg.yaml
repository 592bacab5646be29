# Nominal DDPG: trains with alpha = 0 (no adversary); evaluated against the vertex attack at `alpha`.
# Schema: torchrl_robust.config.DDPGConfig (any other key is an error).
defaults:
  - /algo_schema/ddpg@_here_
  - _self_
