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
# The SAC family's pilot (issue 35) is the same job for sac, ar_sac_1 and ear_sac at 200k frames:
#   JOB=sac_pilot bash docs/results/learning/main_job.sh train ear_sac 0      # ... report
# (OUT /tmp/sac-pilot, small files and slim final checkpoints in record_sac_pilot/, the table in sac_pilot.json).
# The ladder's noise rung (issue 33, deliverable 2) is the main job's EAR-DDPG with one change, the exploration
# noise on the protagonist's action before mixing (Tessler's) instead of on the executed mix (the default):
#   JOB=noise bash docs/results/learning/main_job.sh train ear_ddpg_protagonist 0   # ... report
# (OUT /tmp/noise-job, small files and slim checkpoints in record_noise/, the table in noise_job.json; its pair
# is record_main/ear_ddpg).
set -euo pipefail
cd "$(dirname "$0")/../../.."
JOB="${JOB:-main}"
case "$JOB" in
  main)      FRAMES=300000; SETTINGS="ear_ddpg ar_ddpg_1"; RECORD=record_main; RESULT=main_job.json
             OUT="${OUT:-/tmp/main-job}" ;;
  sac_pilot) FRAMES=200000; SETTINGS="sac ar_sac_1 ear_sac"; RECORD=record_sac_pilot; RESULT=sac_pilot.json
             OUT="${OUT:-/tmp/sac-pilot}" ;;
  noise)     FRAMES=300000; SETTINGS="ear_ddpg_protagonist"; RECORD=record_noise; RESULT=noise_job.json
             OUT="${OUT:-/tmp/noise-job}" ;;
  *) echo "unknown JOB '$JOB': main, sac_pilot or noise" >&2; exit 2 ;;
esac
# OUT lies outside the checkout; the report copies the small files into $RECORD_ROOT/$RECORD/ (the tests
# point RECORD_ROOT outside the checkout)
RECORD_ROOT="${RECORD_ROOT:-docs/results/learning}"
read -r -a TRAIN_ARGS <<< "${TRAIN_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the budget)
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:?stage: train or report}"
COMMON=(env=Hopper-v4 alpha=0.1 "train.total_frames=$FRAMES" train.eval_every=20000 train.eval_episodes=10
        train.checkpoint_every=100000 logger=csv threads=1)

if [[ $stage == train ]]; then
  setting="${2:?setting: one of $SETTINGS}"
  seed="${3:?seed}"
  [[ " $SETTINGS " == *" $setting "* ]] || { echo "unknown setting '$setting' for JOB=$JOB: one of $SETTINGS" >&2; exit 2; }
  case "$setting" in
    ear_ddpg)  args=(algo=ear_ddpg) ;;
    ear_ddpg_protagonist) args=(algo=ear_ddpg exploration.target=protagonist) ;;
    ar_ddpg_1) args=(algo=ar_ddpg algo.update_ratio=1) ;;
    sac)       args=(algo=sac) ;;
    ar_sac_1)  args=(algo=ar_sac algo.update_ratio=1) ;;
    ear_sac)   args=(algo=ear_sac) ;;
  esac
  python run.py "${COMMON[@]}" "${args[@]}" "seed=$seed" "${TRAIN_ARGS[@]}" "hydra.run.dir=$OUT/$setting/seed-$seed"
elif [[ $stage == report ]]; then
  # the later jobs' records keep slim final checkpoints (what a robustness grid evaluates; the main job's
  # record, made before, has the small files only and its runs are gone); their per-seed tables also read the
  # gait at every evaluation mark (pilot_table.py --marks; the main job's README says its marks in prose)
  extra=(); [[ $JOB != main ]] && extra=(--checkpoints --marks)
  python docs/results/learning/pilot_table.py "$OUT" --record "$RECORD_ROOT/$RECORD" \
    --out "$RECORD_ROOT/$RESULT" "${extra[@]}"
else
  echo "unknown stage '$stage': train or report" >&2; exit 2
fi
