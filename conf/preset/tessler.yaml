# @package _global_
# Tessler et al.'s AR-DDPG settings (tesslerc/ActionRobustRL): python run.py algo=ar_ddpg +preset=tessler
# The critic normalises its hidden layers (LayerNorm), as Tessler's code does.
# Not reproduced: the pooled-scalar observation normaliser (a bug).
network:
  actor_cells: [64, 64]
  critic_cells: [64, 64]
  actor_activation: tanh
  critic_activation: tanh
  critic_layer_norm: true
optim:
  actor_lr: 1.0e-4
  adversary_lr: 1.0e-4
  critic_lr: 1.0e-3
  critic_weight_decay: 1.0e-2
  batch_size: 64
  tau: 0.01
  buffer_size: 1000000  # replay_size in Tessler's main.py
exploration:
  noise: ou
  target: protagonist
  sigma: 0.2
train:
  utd_ratio: 0.5
  init_random_frames: 0
env:
  reward_scale: 1.0
algo:
  schedule: alternate
