# AR-DDPG (Tessler et al., ICML 2019): a learned adversary actor.
# update_ratio K = protagonist updates per adversary update (10 -> 10:1, 1 -> 1:1).
# schedule:
#   extra     - the adversary's updates come on top of the protagonist's (every K-th step):
#               the cost the EAR-DDPG paper's Table 1 implies (AR 1:1 6.54 s vs 10:1 3.67 s).
#   alternate - Tessler's code: each gradient step updates the critic plus exactly one player;
#               10:1 and 1:1 then cost the same per step (Tessler's paper's setting).
# Schema: torchrl_robust.config.ARDDPGConfig (any other key is an error).
defaults:
  - /algo_schema/ar_ddpg@_here_
  - _self_

update_ratio: 1
schedule: extra
