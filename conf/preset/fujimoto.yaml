# @package _global_
# The TD3 paper's settings (Fujimoto et al., 2018; sfujim/TD3): python run.py algo=td3 +preset=fujimoto
# Learning rates 3e-4, batch 256, unscaled rewards, 25k uniform-random frames, a plain critic.
# Networks are left to the caller (the paper's 400-300 is the project default; the learning pilot ran
# these settings at 64-64: docs/results/learning/pilot2.sh, variant td3_fujimoto).
network:
  critic_layer_norm: false
optim:
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  batch_size: 256
env:
  reward_scale: 1.0
train:
  init_random_frames: 25000
