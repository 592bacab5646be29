# @package _global_
# The Hopper-v4 study's first edition, docs/results/hopper-v4-v1/ (issue 7): 4 algorithms × 3 seeds at α = 0.1.
#   python run.py +sweep=hopper_study hydra/launcher=local logger=csv
# Rerunning the same command resumes every unfinished run from its last checkpoint and skips
# finished ones (the sweep folder is fixed, not timestamped, for that reason).
# Budget: 300k frames per run with 64-64 networks (Tessler's sizes) so that the 12 runs fit
# about 3.7 h on this 2-core machine; every other setting is the shared default of its time, written out
# by +preset=defaults_v2 (400-300 nets would take about 6 h, see benchmarks/README.md).
defaults:
  - /preset/defaults_v2
  - _self_
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/study/hopper-v4
    # no job number in the folder: a run keeps its folder (and resumes) whatever the sweep order
    subdir: ${trr_dirname:${hydra:job.override_dirname}}
  sweeper:
    params:
      # seed-major, so that an interrupted study has whole seeds; within a seed the two algorithms
      # the question is about first
      seed: 0,1,2
      algo: ar_ddpg,ear_ddpg,ddpg,ar_ddpg_10
network:
  actor_cells: [64, 64]
  critic_cells: [64, 64]
  critic_layer_norm: false  # the first edition's critics (before the LayerNorm default), reproducible
train:
  total_frames: 300000
  eval_every: 20000
  checkpoint_every: 20000
