#!/usr/bin/env bash
# The main job at run.py's defaults (issue 33, deliverable 3): does `python run.py algo=ear_ddpg env=Hopper-v4
# alpha=0.1` train a policy that hops, and does its baseline AR-DDPG(1:1)?
#   bash docs/results/learning/main_job.sh train <setting> <seed>   # one run, e.g. train ear_ddpg 0
#   bash docs/results/learning/main_job.sh report                   # the table; small files -> record_main/
# Settings: ear_ddpg (the README's command 1) and ar_ddpg_1 (AR-DDPG, one adversary update per protagonist
# update). Every other value is run.py's default (the field's settings since 2026-12-21: 256-256 ReLU, plain
# critic, Adam 3e-4, batch 256, a 1M buffer, 25k random frames, unscaled rewards), trained at alpha = 0.1 for
# 300k frames (the main job runs 1M; 300k is where the project's TD3 hops, benchmarks/reference_parity/).
# One run per core: at 256-256 seed stacking gains 1.1-1.2x (benchmarks/README.md), so seeds run as separate
# jobs, about 2 h (EAR-DDPG) and 1.5 h (AR-DDPG) each on a free core of this 2-core VM.
# Evaluated every 20k frames on 10 nominal episodes and 10 under the worst-vertex attack at alpha = 0.1 on
# the same env seeds: return, gait, the critic's calibration (q_bias_ratio) and the attack's paired drop.
# Every final checkpoint is reported; nothing is selected.
set -euo pipefail
cd "$(dirname "$0")/../../.."
OUT="${OUT:-/tmp/main-job}"   # outside the checkout; the small files are copied into record_main/
read -r -a TRAIN_ARGS <<< "${TRAIN_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the budget)
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:?stage: train or report}"
COMMON=(env=Hopper-v4 alpha=0.1 train.total_frames=300000 train.eval_every=20000 train.eval_episodes=10
        train.checkpoint_every=100000 logger=csv threads=1)

if [[ $stage == train ]]; then
  setting="${2:?setting: ear_ddpg or ar_ddpg_1}"
  seed="${3:?seed}"
  case "$setting" in
    ear_ddpg)  args=(algo=ear_ddpg) ;;
    ar_ddpg_1) args=(algo=ar_ddpg algo.update_ratio=1) ;;
    *) echo "unknown setting '$setting': ear_ddpg or ar_ddpg_1" >&2; exit 2 ;;
  esac
  python run.py "${COMMON[@]}" "${args[@]}" "seed=$seed" "${TRAIN_ARGS[@]}" "hydra.run.dir=$OUT/$setting/seed-$seed"
elif [[ $stage == report ]]; then
  python docs/results/learning/pilot_table.py "$OUT" --record docs/results/learning/record_main \
    --out docs/results/learning/main_job.json
else
  echo "unknown stage '$stage': train or report" >&2; exit 2
fi
