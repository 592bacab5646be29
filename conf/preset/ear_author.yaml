# @package _global_
# The EAR-DDPG author's settings (johnny-kim11/Accelerating-Action-Robust-Deep-Deterministic-Policy-Gradient),
# the project's defaults up to 2026-12: python run.py algo=ear_ddpg +preset=ear_author
# Every value is written out, so the paper's setup stays reproducible whatever the defaults become.
# Not reproduced by default: the author's alpha curriculum (algo.alpha_curriculum=true).
network:
  actor_cells: [400, 300]
  critic_cells: [400, 300]
  actor_activation: relu
  critic_activation: silu
  critic_layer_norm: false
optim:
  actor_lr: 1.0e-4
  critic_lr: 5.0e-4
  adversary_lr: 1.0e-4
  critic_weight_decay: 0.0
  batch_size: 128
  gamma: 0.99
  tau: 0.005
  buffer_size: 500000
exploration:
  noise: gaussian
  target: mixed
  sigma: 0.1
train:
  init_random_frames: 10000
  frames_per_batch: 50
  utd_ratio: 1.0
env:
  reward_scale: 0.01
  obs_norm: false
