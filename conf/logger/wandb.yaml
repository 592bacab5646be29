# CSV + wandb run under the run directory. mode null: WANDB_MODE, else offline (never hangs).
backend: wandb
project: torchrl_robust
mode: null
