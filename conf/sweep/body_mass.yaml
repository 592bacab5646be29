# @package _global_
# python run.py -m +sweep=body_mass checkpoint=<run dir or folder of runs>
# Body mass × 0.1 … 2.1 (11 points, as the EAR-DDPG paper), nominal friction, 10 episodes per cell.
hydra:
  mode: MULTIRUN
grid:
  masses: [0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7, 1.9, 2.1]
  frictions: [1.0]
  perturbations: [none]
  episodes: 10
