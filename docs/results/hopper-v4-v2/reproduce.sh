#!/usr/bin/env bash
# Hopper-v4 study, second edition: evaluation of the recorded runs, its record, the report.
#   bash docs/results/hopper-v4-v2/reproduce.sh [eval|record|report|all]
# Training is train.sh (one seed-stacked job per setting and seed group, recorded as it ends: DESIGN.md).
# Everything here reads the record in git, so it runs on a fresh clone. Every evaluation job resumes: rerun
# the same command after an interruption (a job whose grid.json answers the same grid is skipped).
set -euo pipefail
cd "$(dirname "$0")/../../.."
STUDY=docs/results/hopper-v4-v2
RECORD="${RECORD:-$STUDY/record}"
EVAL="${EVAL:-/tmp/hopper-v4-v2/eval}"   # outside the checkout; recorded into $RECORD by the record stage
REPORT="${REPORT:-$STUDY/report}"
read -r -a EVAL_ARGS <<< "${EVAL_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the grids with it)
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:-all}"
case "$stage" in eval|record|report|all) ;; *) echo "unknown stage '$stage': eval, record, report or all" >&2; exit 2 ;; esac
# the action axis: Tessler's random actions, the NR mix with a random adversary, and the worst vertex searched
# with the run's own critic (vertex) and with its family's fixed judge critic (judge_vertex)
ACTIONS='[none,"random_action:0.1","random_action:0.2","random_action:0.3","nr_random:0.1","nr_random:0.2","vertex:0.05","vertex:0.1","vertex:0.2","judge_vertex:0.05","judge_vertex:0.1","judge_vertex:0.2"]'

judge_of() {  # a setting's judge: the independently trained seed-100 run of its family's base algorithm
  case "$1" in
    td3|ar_td3_1|ear_td3) echo "$RECORD/judges/train/judge_td3/seed-100" ;;
    *) echo "$RECORD/judges/train/judge_ddpg/seed-100" ;;
  esac
}

if [[ $stage == eval || $stage == all ]]; then
  for group in train author/train; do
    for dir in "$RECORD/$group"/*/; do
      [[ -d $dir ]] || continue
      setting=$(basename "$dir")
      judge=$(judge_of "$setting")
      if [[ ! -d $judge ]]; then
        echo "no judge for $setting yet ($judge): train it with train.sh judge_<family> 100 100" >&2; exit 1
      fi
      out="$EVAL/${group%/train}"
      # one grid job per setting: all its recorded seeds, every final checkpoint (no selection)
      python run.py -m +sweep=mass_friction hydra/launcher=local grid.workers=2 "checkpoint=$dir" \
        "hydra.sweep.dir=$out/mass_friction" "hydra.sweep.subdir=$setting" "${EVAL_ARGS[@]}"
      python run.py -m +sweep=action_perturbation hydra/launcher=local grid.workers=2 "checkpoint=$dir" \
        "grid.perturbations=$ACTIONS" "grid.judge=$judge" \
        "hydra.sweep.dir=$out/action_perturbation" "hydra.sweep.subdir=$setting" "${EVAL_ARGS[@]}"
    done
  done
fi

if [[ $stage == record || $stage == all ]]; then
  for group in train author; do
    base="$RECORD"; [[ $group == author ]] && base="$RECORD/author"
    [[ -d $EVAL/$group/mass_friction && -d $EVAL/$group/action_perturbation ]] || continue
    python -m torchrl_robust.evaluation.record --out "$base" \
      --sweep "mass_friction=$EVAL/$group/mass_friction" --sweep "action_perturbation=$EVAL/$group/action_perturbation"
  done
fi

if [[ $stage == report || $stage == all ]]; then
  # the planned family (DESIGN.md), Holm-corrected per score
  python -m torchrl_robust.evaluation.report --train "$RECORD/train" --grid "$RECORD/mass_friction" \
    --actions "$RECORD/action_perturbation" --out "$REPORT" --template "$STUDY/results.template.md" \
    --compare "EAR-DDPG:AR-DDPG (1:1)" --compare "EAR-DDPG:AR-DDPG (10:1)" --compare "EAR-DDPG:DDPG" \
    --compare "AR-DDPG (1:1):DDPG" --compare "EAR-TD3:AR-TD3 (1:1)" --compare "EAR-TD3:TD3" \
    --compare "AR-TD3 (1:1):TD3"
  if [[ -d $RECORD/author/mass_friction ]]; then  # the paper's own settings, reported apart (400-300 nets)
    python -m torchrl_robust.evaluation.report --train "$RECORD/author/train" --grid "$RECORD/author/mass_friction" \
      --actions "$RECORD/author/action_perturbation" --out "$REPORT/author" --compare "EAR-DDPG:AR-DDPG (1:1)"
  fi
fi
