# EAR-SAC: EAR-DDPG's worst-vertex adversary (Kim & Shibuya, AAMAS 2026) against SAC's protagonist.
# TD target: the vertex minimising min(Q1', Q2') at the protagonist's next sample (its value is the
# target's next Q, minus the temperature times the sample's own log-probability); actor loss and
# collection: the vertex minimising the live min(Q1, Q2) at the sampled action.
# search as in ear_ddpg.yaml (algo.search=auto for Humanoid-v4). The SAC keys as in sac.yaml.
# Schema: torchrl_robust.config.EARSACConfig (any other key is an error).
defaults:
  - /algo_schema/ear_sac@_here_
  - _self_

search: exhaustive
alpha_curriculum: false   # the EAR author's curriculum (+0.001 every 5,000 steps); not in the paper
temperature_init: 1.0
temperature_lr: 3.0e-4
learn_temperature: true
target_entropy: null
scale_lb: 0.1
