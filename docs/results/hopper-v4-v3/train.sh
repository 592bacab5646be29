#!/usr/bin/env bash
# Hopper-v4 study, third edition (issue 36): one training run of one setting and seed, at run.py's defaults.
#   bash <study>/train.sh <setting> <seed>        # e.g. train.sh ear_ddpg 0
# Settings: the planned pairs' arms ear_ddpg ar_ddpg_1 ear_td3 ar_td3_1 (seeds 0-7), the baselines ddpg
# ar_ddpg_10 td3 (seeds 0-7, or 0-3 in the reduced plan: DESIGN.md), and the judges judge_ddpg judge_td3
# (seed 100: one critic per family, trained apart, that searches the judge_vertex attacks).
# One seed per job (at 256-256 seed stacking buys 1.02-1.20x on this CPU, benchmarks/README.md); run each
# EAR job beside the AR(1:1) job of its family and seed, so that both halves of the runs' cost ratio ran
# on one machine, and start a job only where its logged estimate (after 2,000 learning frames) fits the
# session: a part-trained run does not survive the session's VM.
# Seed s lands in $OUT/<group>/<setting>/seed-<s>/ (group: train, or judges). Record each run the moment it
# ends (the record is in git, $OUT is not):
#   bash <study>/reproduce.sh record-train
# Every setting: Hopper-v4, alpha = 0.1, 300k frames, run.py's defaults (the field's settings: 256-256 ReLU,
# plain critic, Adam 3e-4, batch 256, a 1M buffer, 25k random frames, unscaled rewards), evaluated every
# 20k frames on 10 nominal and 10 attacked episodes: the main job's own settings (docs/results/learning/).
set -euo pipefail
STUDY="$(cd "$(dirname "$0")" && pwd)"   # the scripts find their folder: it moves to hopper-v4/ (DESIGN.md)
cd "$STUDY/../../.."
OUT="${OUT:-/tmp/hopper-v4-v3}"   # outside the checkout: outputs/ is laid anew every session
read -r -a TRAIN_ARGS <<< "${TRAIN_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the budget)
export WANDB_MODE="${WANDB_MODE:-disabled}"
setting="${1:?setting: one of the case names below}"
seed="${2:?seed}"
[[ $# -eq 2 && "$seed" =~ ^[0-9]+$ ]] || { echo "bad seed '${*:2}': give one integer, e.g. $0 $setting 3" >&2; exit 2; }
COMMON=(env=Hopper-v4 alpha=0.1 train.total_frames=300000 train.eval_every=20000 train.eval_episodes=10
        train.checkpoint_every=100000 logger=csv threads=1)   # and seed=<seed>: the only per-run override
group=train
case "$setting" in
  ddpg)       args=(algo=ddpg) ;;
  ar_ddpg_10) args=(algo=ar_ddpg_10) ;;
  ar_ddpg_1)  args=(algo=ar_ddpg algo.update_ratio=1) ;;
  ear_ddpg)   args=(algo=ear_ddpg) ;;
  td3)        args=(algo=td3) ;;
  ar_td3_1)   args=(algo=ar_td3 algo.update_ratio=1) ;;
  ear_td3)    args=(algo=ear_td3) ;;
  judge_ddpg) args=(algo=ddpg); group=judges ;;
  judge_td3)  args=(algo=td3); group=judges ;;
  *) echo "unknown setting '$setting': ddpg ar_ddpg_10 ar_ddpg_1 ear_ddpg td3 ar_td3_1 ear_td3 judge_ddpg judge_td3" >&2; exit 2 ;;
esac
if [[ $group == judges && $seed != 100 ]]; then echo "the judges train seed 100 (DESIGN.md), not $seed" >&2; exit 2; fi
job="$OUT/$group/$setting"
# the setting's folder holds one single run per seed (seed-<s>/) and, like a seed-stacked job's folder, the
# overrides its seeds share in .hydra/overrides.yaml: the record tool then files each seed's run under the
# setting, refuses a run of other settings there, and checkpoint=<setting folder> evaluates its seeds
shared=("${COMMON[@]}" "${args[@]}" "${TRAIN_ARGS[@]}")
python - "$job" "${shared[@]}" <<'PY'
import os, sys, yaml
from pathlib import Path
job, overrides = Path(sys.argv[1]), [o for o in sys.argv[2:] if o]
marker = job / ".hydra" / "overrides.yaml"
if marker.exists() and sorted(yaml.safe_load(marker.read_text()) or []) != sorted(overrides):
    sys.exit(f"{job} holds seeds of another setting ({marker}): give this one another OUT")
marker.parent.mkdir(parents=True, exist_ok=True)
tmp = marker.with_suffix(f".{os.getpid()}.tmp")
tmp.write_text(yaml.safe_dump(overrides, default_flow_style=False, sort_keys=False))
os.replace(tmp, marker)  # two jobs of one setting write the same file
PY
dir="$job/seed-$seed"
echo "[hopper-v4-v3] $setting seed $seed -> $dir"
python run.py "${COMMON[@]}" "${args[@]}" "${TRAIN_ARGS[@]}" "seed=$seed" "hydra.run.dir=$dir"
