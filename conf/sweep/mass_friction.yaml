# @package _global_
# python run.py -m +sweep=mass_friction checkpoint=<run dir or folder of runs>
# 11 masses × 5 frictions (all geoms: Hopper's foot friction 2.0 dominates the floor's, see the notes).
hydra:
  mode: MULTIRUN
grid:
  masses: [0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7, 1.9, 2.1]
  frictions: [0.5, 0.75, 1.0, 1.25, 1.5]
  perturbations: [none]
  episodes: 10
