# @package _global_
# python run.py -m +sweep=action_perturbation checkpoint=<run dir or folder of runs>
# Nominal dynamics; Tessler's random-action test, NR mix with a random adversary, worst-case vertex attack.
hydra:
  mode: MULTIRUN
grid:
  masses: [1.0]
  frictions: [1.0]
  perturbations: [none, "random_action:0.1", "random_action:0.2", "random_action:0.3",
                  "nr_random:0.1", "nr_random:0.2", "vertex:0.05", "vertex:0.1", "vertex:0.2"]
  episodes: 10
