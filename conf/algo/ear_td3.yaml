# EAR-TD3: EAR-DDPG's worst-vertex adversary (Kim & Shibuya, AAMAS 2026) on TD3's twin critics.
# TD target: the vertex minimising min(Q1', Q2') at the smoothed target action (its value is the
# target's next value); actor loss and collection: the vertex minimising Q1.
# search / max_vertices as in ear_ddpg.yaml (algo.search=auto for Humanoid-v4).
# Schema: torchrl_robust.config.EARTD3Config (any other key is an error).
defaults:
  - /algo_schema/ear_td3@_here_
  - _self_

search: exhaustive
alpha_curriculum: false   # the EAR author's curriculum (+0.001 every 5,000 steps); not in the paper
policy_delay: 2
policy_noise: 0.2   # in half-widths of the action box, see td3.yaml
noise_clip: 0.5
