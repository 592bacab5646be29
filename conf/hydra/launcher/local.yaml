# Parallel jobs on this machine (joblib/loky; one torch thread per worker).
defaults:
  - joblib
n_jobs: 2
