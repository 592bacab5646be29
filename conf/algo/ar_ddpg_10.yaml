# AR-DDPG at 10:1 (the paper's cheaper baseline), for sweeps: algo=ddpg,ar_ddpg_10,ar_ddpg,ear_ddpg
defaults:
  - ar_ddpg
  - _self_

update_ratio: 10
