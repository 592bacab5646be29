# python run.py algo=ear_ddpg env=Hopper-v4 alpha=0.1
# Schema: torchrl_robust/config.py (typos and wrong types fail at compose time).
defaults:
  - base_config
  - algo: ear_ddpg
  - env: Hopper-v4
  - logger: wandb
  - _self_

alpha: 0.1
seed: 0
device: cpu

# The shared defaults are the field's settings (CleanRL's td3/ddpg_continuous_action, the TD3 paper):
# 256-256 ReLU actor and plain critic, Adam 3e-4, batch 256, a 1M buffer, 25k uniform-random frames,
# unscaled rewards. At them the project's TD3 matches Stable-Baselines3's on Hopper-v4
# (benchmarks/reference_parity/), and DDPG's critic stays calibrated where the earlier defaults' diverged
# (Q/MC 4.3 vs 98 at 200k frames, benchmarks/learning_ladder/). Set here, not in the schema, so that a run
# saved before (its config.yaml lacks a key added since) still loads as it trained; the earlier defaults,
# under which the recorded studies trained, are +preset=defaults_v2.
network:
  actor_cells: [256, 256]
  critic_cells: [256, 256]
  critic_activation: relu
  critic_layer_norm: false
optim:
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  adversary_lr: 3.0e-4
  batch_size: 256
  buffer_size: 1000000
train:
  init_random_frames: 25000
env:
  reward_scale: 1.0

hydra:
  help:
    app_name: torchrl_robust
    header: |
      torchrl_robust: Action-robust reinforcement learning (the NR-MDP: the env runs (1-alpha)*a + alpha*adv)
      as TorchRL components. Trains DDPG, AR-DDPG, EAR-DDPG and their TD3 and SAC versions; with checkpoint=<run
      dir> it evaluates finished runs on a robustness grid instead.

        python run.py algo=ear_ddpg env=Hopper-v4 alpha=0.1                   # train (resumes if rerun)
        python run.py -m algo=ddpg,ear_ddpg "seeds=[0,1,2]"                   # a sweep, seeds in one process
        python run.py -m +sweep=body_mass checkpoint=outputs/runs/Hopper-v4  # evaluate every run below

      Every key is typed (torchrl_robust/config.py): a typo or a bad value fails before any file is written.
      Any registered gymnasium id with a bounded Box action space: env.name=<id> (env=<config> for the
      shipped ones below). algo_schema holds the typed schemas behind algo (not selectable).
    footer: |
      README.md has the defaults, their sources, and the results. Hydra's own flags: --hydra-help.
  run:
    # Same command -> same folder -> rerunning it resumes from the last checkpoint.
    # Evaluation jobs (checkpoint=...) go under outputs/eval/, never into a training run's folder.
    dir: ${trr_run_dir:${oc.select:checkpoint,null},${env.name},${algo.name},${hydra:job.override_dirname}}
  sweep:
    # same sweep command -> same folders -> rerunning it resumes every unfinished job
    dir: ${trr_sweep_dir:${hydra.overrides.task}}
    subdir: ${trr_job_dir:${hydra:job.num},${oc.select:checkpoint,null},${hydra:job.override_dirname}}
  job:
    config:
      override_dirname:
        # no '=' or ',' in folder names: they can then be passed back as checkpoint=<dir> unquoted
        kv_sep: "-"
        item_sep: "__"
        exclude_keys: [resume, device, threads, logger, logger.mode, hydra.launcher.n_jobs, checkpoint, sweep]
  callbacks:
    # summary.csv / summary.json / plots at the sweep root when a multirun ends (failed jobs listed)
    summary:
      _target_: torchrl_robust.evaluation.summarize.SummaryCallback
      plots: true  # false: summary.csv / summary.json only (no matplotlib at the end of the sweep)
