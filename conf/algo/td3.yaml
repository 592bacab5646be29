# TD3 (Fujimoto et al., ICML 2018): twin critics, clipped double-Q, target policy smoothing, delayed
# actor and target updates. Trains at alpha = 0 like DDPG; evaluated against the vertex attack at `alpha`.
# policy_noise / noise_clip are in action-box units: the loss gets value * (high - low) / 2 per
# dimension (TD3's 0.2 / 0.5 on [-1, 1]; Fujimoto's value * max_action on [-m, m]).
# Schema: torchrl_robust.config.TD3Config (any other key is an error).
defaults:
  - /algo_schema/td3@_here_
  - _self_

policy_delay: 2
policy_noise: 0.2
noise_clip: 0.5
