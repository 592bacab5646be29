# AR-TD3: AR-DDPG's learned adversary actor (Tessler et al., ICML 2019) on TD3's twin critics.
# The adversary minimises Q1 as the TD3 loss trains it; its target copy gives the TD target's
# adversary action. update_ratio / schedule as in ar_ddpg.yaml, counted in actor (delayed) steps:
# the protagonist and the adversary only update every policy_delay critic steps.
# Schema: torchrl_robust.config.ARTD3Config (any other key is an error).
defaults:
  - /algo_schema/ar_td3@_here_
  - _self_

update_ratio: 1
schedule: extra
policy_delay: 2
policy_noise: 0.2   # in half-widths of the action box, see td3.yaml
noise_clip: 0.5
