# SAC (Haarnoja et al., 2018; the v2 loss): twin critics, a TanhNormal policy into the action box,
# the entropy temperature tuned towards -dim(A). Trains at alpha = 0 like DDPG; evaluated against the
# vertex attack at `alpha`. Exploration is the policy's own sampling: the exploration group's noise is
# not used; evaluation runs the deterministic action (the squashed mean).
# "temperature" is SACLoss's alpha; in this project alpha is the NR-MDP mixing coefficient.
# Schema: torchrl_robust.config.SACConfig (any other key is an error).
defaults:
  - /algo_schema/sac@_here_
  - _self_

temperature_init: 1.0     # TorchRL's SACLoss alpha_init
temperature_lr: 3.0e-4    # TorchRL's sota SAC
learn_temperature: true
target_entropy: null      # -dim(A)
scale_lb: 0.1             # the policy's smallest pre-tanh std (TorchRL's sota SAC)
