#!/usr/bin/env bash
# Hopper-v4 study, third edition: the record of the training runs, their evaluation, its record, the report.
#   bash <study>/reproduce.sh record-train        # after each train.sh job: its run into record/ (git)
#   bash <study>/reproduce.sh [eval|record|report|all]
#   bash <study>/reproduce.sh eval <setting>...   # only these recorded settings (a session's new runs)
# Training is train.sh (DESIGN.md: settings, seeds, the order of the jobs). Everything but record-train reads
# the record in git, so it runs on a fresh clone. Every evaluation job resumes: rerun the same command after
# an interruption; a job starts from its recorded grid.json when $EVAL has none, so only the runs recorded
# since are evaluated. Every final checkpoint is evaluated, none is selected.
set -euo pipefail
STUDY="$(cd "$(dirname "$0")" && pwd)"   # the scripts find their folder: it moves to hopper-v4/ (DESIGN.md)
cd "$STUDY/../../.."
# relative to the checkout: the record's grid.json files and the report name their runs and judges by path,
# so a clone elsewhere (or the folder's move) reads and resumes them
STUDY="$(realpath --relative-to=. "$STUDY")"
OUT="${OUT:-/tmp/hopper-v4-v3}"             # train.sh's runs (record-train reads them)
RECORD="${RECORD:-$STUDY/record}"
EVAL="${EVAL:-/tmp/hopper-v4-v3-eval}"      # outside the checkout; recorded into $RECORD by the record stage
REPORT="${REPORT:-$STUDY}"                  # results.md, results.json, the summaries and figures
plots=(); [[ ${REPORT_PLOTS:-1} == 0 ]] && plots=(--no-plots)   # 0: the tables only (the tests compare them)
read -r -a EVAL_ARGS <<< "${EVAL_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the grids with it)
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:-all}"
case "$stage" in record-train|eval|record|report|all) ;; *)
  echo "unknown stage '$stage': record-train, eval, record, report or all" >&2; exit 2 ;; esac
only=("${@:2}")
if (( ${#only[@]} )); then
  [[ $stage == eval ]] || { echo "settings (${only[*]}) are for the eval stage only, not '$stage'" >&2; exit 2; }
  recorded=$(for d in "$RECORD"/train/*/; do if [[ -d $d ]]; then basename "$d"; fi; done)
  for s in "${only[@]}"; do
    grep -qxF -- "$s" <<< "$recorded" || {
      echo "setting '$s' has no recorded runs in $RECORD; recorded: $(echo $recorded)" >&2; exit 2; }
  done
fi
# the action axis, as in the second edition: random actions, the NR mix with a random adversary, and the worst
# vertex searched with the run's own critic (vertex) and with its family's judge critic (judge_vertex)
ACTIONS="${ACTIONS:-}"   # the tests cut the list
[[ -n $ACTIONS ]] || ACTIONS='[none,"random_action:0.1","random_action:0.2","random_action:0.3","nr_random:0.1","nr_random:0.2","vertex:0.05","vertex:0.1","vertex:0.2","judge_vertex:0.05","judge_vertex:0.1","judge_vertex:0.2"]'

if [[ $stage == record-train ]]; then
  for group in train judges; do
    [[ -d $OUT/$group ]] || continue
    case $group in train) out=$RECORD ;; judges) out=$RECORD/judges ;; esac   # <out>/train/<setting>/seed-<s>
    python -m torchrl_robust.evaluation.record --train "$OUT/$group" --out "$out"
  done
  exit 0
fi

if [[ $stage == eval || $stage == all ]]; then
  # each family's judge by the rule fixed before any evaluation (torchrl_robust.evaluation.judges)
  judges=$(python -m torchrl_robust.evaluation.judges "$RECORD/judges/train")   # set -e: a crash stops here
  read -r DDPG_JUDGE TD3_JUDGE <<< "$judges"
  if [[ -z $TD3_JUDGE || $DDPG_JUDGE == - ]]; then
    echo "the judges are not both recorded yet: train.sh judge_ddpg 100 and judge_td3 100, then record-train" >&2
    exit 1
  fi
  echo "[hopper-v4-v3] judges: DDPG family $DDPG_JUDGE, TD3 family $TD3_JUDGE"
  for dir in "$RECORD"/train/*/; do
    [[ -d $dir ]] || continue
    setting=$(basename "$dir")
    if (( ${#only[@]} )) && [[ " ${only[*]} " != *" $setting "* ]]; then continue; fi
    case "$setting" in
      ddpg|ar_ddpg_10|ar_ddpg_1|ear_ddpg) judge=$DDPG_JUDGE ;;
      td3|ar_td3_1|ear_td3) judge=$TD3_JUDGE ;;
      *) echo "recorded setting '$setting' has no family judge: add it to the case list in $0" >&2; exit 2 ;;
    esac
    for sweep in mass_friction action_perturbation; do  # resume from the record where $EVAL is new
      if [[ -f $RECORD/$sweep/$setting/grid.json && ! -f $EVAL/$sweep/$setting/grid.json ]]; then
        mkdir -p "$EVAL/$sweep/$setting" && cp "$RECORD/$sweep/$setting/grid.json" "$RECORD/$sweep/$setting/grid.csv" "$EVAL/$sweep/$setting/"
      fi
    done
    # one grid job per setting: all its recorded seeds, every final checkpoint
    python run.py -m +sweep=mass_friction hydra/launcher=local grid.workers=2 "checkpoint=$dir" \
      "hydra.sweep.dir=$EVAL/mass_friction" "hydra.sweep.subdir=$setting" "${EVAL_ARGS[@]}"
    python run.py -m +sweep=action_perturbation hydra/launcher=local grid.workers=2 "checkpoint=$dir" \
      "grid.perturbations=$ACTIONS" "grid.judge=$judge" \
      "hydra.sweep.dir=$EVAL/action_perturbation" "hydra.sweep.subdir=$setting" "${EVAL_ARGS[@]}"
  done
fi

if [[ $stage == record || $stage == all ]]; then
  [[ -d $EVAL/mass_friction && -d $EVAL/action_perturbation ]] || { echo "nothing evaluated in $EVAL yet" >&2; exit 1; }
  python -m torchrl_robust.evaluation.record --out "$RECORD" \
    --sweep "mass_friction=$EVAL/mass_friction" --sweep "action_perturbation=$EVAL/action_perturbation"
fi

if [[ $stage == report || $stage == all ]]; then
  # DESIGN.md's statistics, fixed before the runs: the two planned pairs, Holm over them on the three primary
  # scores, TOST at +-300 on the grid mean and the worst cell, the hoppers-only reading, the runs' cost ratio
  python -m torchrl_robust.evaluation.report --train "$RECORD/train" --grid "$RECORD/mass_friction" \
    --actions "$RECORD/action_perturbation" --out "$REPORT" --template "$STUDY/results.template.md" \
    --compare "EAR-DDPG:AR-DDPG (1:1)" --compare "EAR-TD3:AR-TD3 (1:1)" \
    --primary-scores grid_mean worst_cell judge_attacked --equivalence-margin 300 --by-gait --runs-cost \
    --budget-targets 100 200 300 "${plots[@]}"
fi
