# EAR-DDPG (Kim & Shibuya, AAMAS 2026): the worst vertex of the action box, no adversary network.
# search: exhaustive (2^N critic evaluations), sign (first-order vertex, any N), auto (exhaustive up
# to 256 vertices, sign beyond: use it for Humanoid-v4).
# Schema: torchrl_robust.config.EARDDPGConfig (any other key is an error).
defaults:
  - /algo_schema/ear_ddpg@_here_
  - _self_

search: exhaustive
alpha_curriculum: false   # the author's code raises alpha by 0.001 every 5,000 steps; not in the paper
