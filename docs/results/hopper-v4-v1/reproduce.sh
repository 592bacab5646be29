#!/usr/bin/env bash
# Reproduces docs/results/hopper-v4-v1/: bash docs/results/hopper-v4-v1/reproduce.sh [train|eval|report|all]
# Every stage resumes: after an interruption, rerun the same command. Training runs continue from
# their last checkpoint (finished ones are skipped); evaluation jobs whose grid.json answers the same
# grid on the same checkpoint are skipped; only finished training runs are evaluated.
set -euo pipefail
cd "$(dirname "$0")/../../.."
STUDY="${STUDY:-outputs/study/hopper-v4}"    # the training sweep (fixed in conf/sweep/hopper_study.yaml)
EVAL="${EVAL:-outputs/study/hopper-v4-eval}"  # the evaluation sweeps
REPORT="${REPORT:-docs/results/hopper-v4-v1}"
RECORD="${RECORD:-$REPORT/record}"          # what the report reads (see torchrl_robust.evaluation.record)
# the study's prose around the generated tables of results.md
TEMPLATE="${TEMPLATE:-docs/results/hopper-v4-v1/results.template.md}"
# extra Hydra overrides for the evaluation jobs (the tests shrink the grids with it)
read -r -a EVAL_ARGS <<< "${EVAL_OVERRIDES:-}"
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:-all}"

if [[ $stage == train || $stage == all ]]; then
  # 4 algorithms x 3 seeds, 300k frames each, 2 jobs at a time
  python run.py +sweep=hopper_study hydra/launcher=local logger=csv
  # seeds 3 and 4 of the two algorithms the question is about: at 3 vs 3 runs an exact permutation
  # test cannot go below p = 0.1, at 5 vs 5 it can reach 0.008
  python run.py +sweep=hopper_study hydra/launcher=local logger=csv seed=3,4 algo=ar_ddpg,ear_ddpg
fi

if [[ $stage == eval || $stage == all ]]; then
  runs=$(python - "$STUDY" <<'PY'
import sys
from pathlib import Path
from torchrl_robust.trainers.checkpoint import run_complete
done = [p.parent for p in sorted(Path(sys.argv[1]).glob("*/result.json")) if run_complete(p.parent)]
print(",".join(str(p) for p in done))
PY
)
  if [[ -z $runs ]]; then echo "no finished training run under $STUDY yet" >&2; exit 1; fi
  # one job per run, named after it (stable as more runs finish); one process per job
  for sweep in mass_friction action_perturbation; do
    python run.py -m "+sweep=$sweep" hydra/launcher=local grid.workers=1 "checkpoint=$runs" \
      "hydra.sweep.dir=$EVAL/$sweep" 'hydra.sweep.subdir="${trr_basename:${checkpoint}}"' "${EVAL_ARGS[@]}"
  done
fi

if [[ $stage == record || $stage == all ]]; then
  python -m torchrl_robust.evaluation.record --train "$STUDY" --sweep "mass_friction=$EVAL/mass_friction" \
    --sweep "action_perturbation=$EVAL/action_perturbation" --out "$RECORD"
fi

if [[ $stage == report || $stage == all ]]; then
  python -m torchrl_robust.evaluation.report --train "$RECORD/train" --grid "$RECORD/mass_friction" \
    --actions "$RECORD/action_perturbation" --out "$REPORT" --template "$TEMPLATE"
fi
