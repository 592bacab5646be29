#!/usr/bin/env bash
# Hopper-v4 study, second edition: evaluation of the recorded runs, its record, the report.
#   bash docs/results/hopper-v4/reproduce.sh [eval|record|report|all|cost]
#   bash docs/results/hopper-v4/reproduce.sh eval <setting>...   # only these recorded settings, e.g. the
#        ones a session just trained (a job of an evaluated setting finds its runs done from the files,
#        without importing torch, in a few seconds)
# Training is train.sh (one seed-stacked job per setting and seed group, recorded as it ends: DESIGN.md).
# Everything here reads the record in git, so it runs on a fresh clone. Every evaluation job resumes: rerun
# the same command after an interruption (a job whose grid.json answers the same grid is skipped, and one
# cut midway resumes at its first unfinished run). The evaluation can be spread over sessions: a job starts
# from its recorded grid.json when $EVAL has none, so only the runs added since it was recorded are run.
# `cost` (not part of `all`: ~30 min of one core; a job beside it slows every case of a round alike, and the
# ratios are paired per round) times every training setting on this one machine in interleaved rounds into
# $RECORD/cost_same_vm.json: the runs come from sessions whose machines differ in speed, so the report takes
# the algorithms' cost ratios from it, beside the runs' own.
set -euo pipefail
cd "$(dirname "$0")/../../.."
STUDY=docs/results/hopper-v4
RECORD="${RECORD:-$STUDY/record}"
EVAL="${EVAL:-/tmp/hopper-v4-v2/eval}"   # outside the checkout; recorded into $RECORD by the record stage
REPORT="${REPORT:-$STUDY}"   # results.md, results.json, the summaries and figures, beside README.md
plots=(); [[ ${REPORT_PLOTS:-1} == 0 ]] && plots=(--no-plots)   # 0: the tables only (the tests compare them)
read -r -a EVAL_ARGS <<< "${EVAL_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the grids with it)
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:-all}"
case "$stage" in eval|record|report|all|cost) ;; *) echo "unknown stage '$stage': eval, record, report, all or cost" >&2; exit 2 ;; esac
only=("${@:2}")   # eval: the settings to evaluate (default: every recorded one)
if (( ${#only[@]} )); then
  [[ $stage == eval ]] || { echo "settings (${only[*]}) are for the eval stage only, not '$stage'" >&2; exit 2; }
  recorded_settings=$(for d in "$RECORD"/train/*/ "$RECORD"/author/train/*/; do if [[ -d $d ]]; then basename "$d"; fi; done)
  for s in "${only[@]}"; do
    grep -qx -- "$s" <<< "$recorded_settings" || {
      echo "setting '$s' has no recorded runs in $RECORD; recorded: $(echo $recorded_settings)" >&2; exit 2; }
  done
fi
# the action axis: Tessler's random actions, the NR mix with a random adversary, and the worst vertex searched
# with the run's own critic (vertex) and with its family's fixed judge critic (judge_vertex)
ACTIONS='[none,"random_action:0.1","random_action:0.2","random_action:0.3","nr_random:0.1","nr_random:0.2","vertex:0.05","vertex:0.1","vertex:0.2","judge_vertex:0.05","judge_vertex:0.1","judge_vertex:0.2"]'

judge_of() {  # after choose_judges (below)
  case "$1" in
    td3|ar_td3_1|ear_td3) echo "$TD3_JUDGE" ;;
    *) echo "$DDPG_JUDGE" ;;
  esac
}

resume_from_record() {  # <recorded job dir> <job dir>: its recorded runs are not evaluated again
  if [[ -f $1/grid.json && ! -f $2/grid.json ]]; then mkdir -p "$2" && cp "$1/grid.json" "$1/grid.csv" "$2/"; fi
}

if [[ $stage == eval || $stage == all ]]; then
  # each family's judge, by the rule DESIGN.md fixed before any evaluation (choose_judges.py): its own
  # seed-100 run, or the other family's where that one is more than twice as well calibrated
  judges=$(python "$STUDY/choose_judges.py" "$RECORD/judges/train")
  read -r DDPG_JUDGE TD3_JUDGE <<< "$judges"
  if [[ $DDPG_JUDGE == - ]]; then  # checked before any evaluation: the rule needs both judges
    echo "the judges are not both recorded yet: train.sh judge_ddpg 100 100 and judge_td3 100 100, then record" >&2
    exit 1
  fi
  echo "[hopper-v4] judges: DDPG family $DDPG_JUDGE, TD3 family $TD3_JUDGE"
  for group in train author/train; do
    for dir in "$RECORD/$group"/*/; do
      [[ -d $dir ]] || continue
      setting=$(basename "$dir")
      if (( ${#only[@]} )) && ! printf '%s\n' "${only[@]}" | grep -qx -- "$setting"; then continue; fi
      judge=$(judge_of "$setting")
      out="$EVAL/${group%/train}"
      recorded="$RECORD/${group%train}"   # $RECORD/ or $RECORD/author/
      resume_from_record "${recorded}mass_friction/$setting" "$out/mass_friction/$setting"
      resume_from_record "${recorded}action_perturbation/$setting" "$out/action_perturbation/$setting"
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

if [[ $stage == cost ]]; then
  # every train.sh setting at S = 1, 2 and 4, interleaved; 5 rounds of 1,000 frames each (the per-round
  # ratio is the one the report shows)
  python benchmarks/train_speed.py --suite study_jobs --rounds "${COST_ROUNDS:-5}" --out "$RECORD/cost_same_vm.json"
fi

if [[ $stage == report || $stage == all ]]; then
  cost=()
  [[ -f $RECORD/cost_same_vm.json ]] && cost=(--cost-benchmark "$RECORD/cost_same_vm.json")
  # the planned family (DESIGN.md), Holm-corrected per score; the budget targets size a bigger study
  python -m torchrl_robust.evaluation.report --train "$RECORD/train" --grid "$RECORD/mass_friction" \
    --actions "$RECORD/action_perturbation" --out "$REPORT" --template "$STUDY/results.template.md" \
    --compare "EAR-DDPG:AR-DDPG (1:1)" --compare "EAR-DDPG:AR-DDPG (10:1)" --compare "EAR-DDPG:DDPG" \
    --compare "AR-DDPG (1:1):DDPG" --compare "EAR-TD3:AR-TD3 (1:1)" --compare "EAR-TD3:TD3" \
    --compare "AR-TD3 (1:1):TD3" --budget-targets 100 200 300 "${cost[@]}" "${plots[@]}"
  if [[ -d $RECORD/author/mass_friction ]]; then  # the paper's own settings, reported apart (400-300 nets)
    python -m torchrl_robust.evaluation.report --train "$RECORD/author/train" --grid "$RECORD/author/mass_friction" \
      --actions "$RECORD/author/action_perturbation" --out "$REPORT/author" --template "$STUDY/results_author.template.md" \
      --compare "EAR-DDPG:AR-DDPG (1:1)" "${plots[@]}"
  fi
fi
