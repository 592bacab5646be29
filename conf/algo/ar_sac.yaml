# AR-SAC: AR-DDPG's learned adversary actor (Tessler et al., ICML 2019) against SAC's protagonist.
# The adversary minimises min(Q1, Q2) at the mix of a sample of the protagonist and its own action;
# its target copy gives the TD target's adversary action. update_ratio / schedule as in ar_ddpg.yaml
# (the temperature updates with the protagonist). The SAC keys as in sac.yaml.
# Schema: torchrl_robust.config.ARSACConfig (any other key is an error).
defaults:
  - /algo_schema/ar_sac@_here_
  - _self_

update_ratio: 1
schedule: extra
temperature_init: 1.0
temperature_lr: 3.0e-4
learn_temperature: true
target_entropy: null
scale_lb: 0.1
