# @package _global_
# run.py's shared defaults up to 2026-12-21, under which the first two Hopper-v4 studies, the learning
# pilots and the benchmarks' older JSONs were trained: python run.py algo=ear_ddpg +preset=defaults_v2
# The author's settings (+preset=ear_author) with the LayerNorm critic the learning pilot chose
# (docs/results/learning/). Every value is written out, so those runs rebuild unchanged whatever the
# defaults become; the studies' scripts name this preset. Replaced as the default by the field's
# settings (conf/config.yaml): benchmarks/learning_ladder/ found this critic diverging on Hopper-v4
# (Q/MC 2 at 20k frames, 98-152 from 150k, DDPG at 400-300).
network:
  actor_cells: [400, 300]
  critic_cells: [400, 300]
  actor_activation: relu
  critic_activation: silu
  critic_layer_norm: true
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
