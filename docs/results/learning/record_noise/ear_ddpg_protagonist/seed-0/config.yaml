alpha: 0.1
seed: 0
seeds: null
device: cpu
resume: true
threads: 1
compile: none
checkpoint: null
grid:
  masses:
  - 1.0
  frictions:
  - 1.0
  perturbations:
  - none
  episodes: 10
  seed: 12345
  workers: 2
  scale_inertia: false
  allow_incomplete: false
  judge: null
algo:
  name: ear_ddpg
  alpha_curriculum: false
  curriculum_step: 0.001
  curriculum_every: 5000
  search: exhaustive
  max_vertices: 4096
env:
  name: Hopper-v4
  max_episode_steps: null
  reward_scale: 1.0
  obs_norm: false
  obs_norm_steps: 1000
  mass_scale: 1.0
  friction_scale: 1.0
  mass_bodies: null
  friction_geoms: null
  scale_inertia: false
network:
  actor_cells:
  - 256
  - 256
  critic_cells:
  - 256
  - 256
  actor_activation: relu
  critic_activation: relu
  critic_layer_norm: false
optim:
  actor_lr: 0.0003
  critic_lr: 0.0003
  adversary_lr: 0.0003
  critic_weight_decay: 0.0
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  buffer_size: 1000000
exploration:
  noise: gaussian
  target: protagonist
  sigma: 0.1
  ou_theta: 0.15
  ou_dt: 0.01
train:
  total_frames: 300000
  init_random_frames: 25000
  frames_per_batch: 50
  utd_ratio: 1.0
  eval_every: 20000
  eval_episodes: 10
  eval_adversary: true
  checkpoint_every: 100000
  log_every: 1000
logger:
  backend: csv
  project: torchrl_robust
  mode: null
