# @package _global_
# python run.py +sweep=train_algos hydra/launcher=local   (algorithms × seeds; 2 jobs at a time here)
# AR-DDPG at 10:1 and 1:1 both appear, as in the paper.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      algo: ddpg,ar_ddpg_10,ar_ddpg,ear_ddpg
      seed: 0,1,2
