# @package _global_
# The TD3 paper's settings (Fujimoto et al., 2018; sfujim/TD3): python run.py algo=td3 +preset=fujimoto
# 400-300 ReLU networks and a plain critic, Adam 3e-4, batch 256, a 1M buffer, unscaled rewards, 25k
# uniform-random frames. Every value is written out, so the paper's setup stays reproducible whatever the
# defaults become (the defaults differ from it only in the networks: CleanRL's 256-256). Until 2026-12-21
# the critic's activation came from the defaults (SiLU then); the paper's is ReLU.
network:
  actor_cells: [400, 300]
  critic_cells: [400, 300]
  actor_activation: relu
  critic_activation: relu
  critic_layer_norm: false
optim:
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  buffer_size: 1000000
exploration:
  noise: gaussian
  target: mixed
  sigma: 0.1
env:
  reward_scale: 1.0
train:
  init_random_frames: 25000
  utd_ratio: 1.0
