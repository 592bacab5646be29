#!/usr/bin/env bash
# Hopper-v4 study, second edition (issue 16): one seed-stacked training job of one algorithm setting.
#   bash docs/results/hopper-v4/train.sh <setting> <first-seed> <last-seed>
#   bash docs/results/hopper-v4/train.sh <setting> <seed>,<seed>,...   # any seeds, e.g. 3,7
#   e.g. bash docs/results/hopper-v4/train.sh ddpg 0 7      # 8 seeds in one process, ~2 h on a free core
#        bash docs/results/hopper-v4/train.sh ear_ddpg 0 2  # EAR/AR: at most 4 seeds per job (DESIGN.md)
# Seed s of <setting> lands in $OUT/<group>/<setting>/seed-<s>/, exactly as a single run with seed=s would;
# jobs of the same setting with other seeds (later sessions) add seed folders beside it. The groups are
# reported apart, because a report pools runs by algorithm: train (the 64-64 study), train-author (the
# paper's own settings, +preset=ear_author) and judges (one independently trained critic per family, seed
# 100, that searches the judge_vertex attacks). Record each job as soon as it ends (the record is in git;
# $OUT and its replay buffers do not survive the session):
#   python -m torchrl_robust.evaluation.record --train "$OUT/train" --out docs/results/hopper-v4/record
#   (train-author: --out .../record/author; judges: --out .../record/judges; each gets its own train/)
# Design, budget and power: DESIGN.md. Every setting: Hopper-v4, alpha = 0.1, 500k frames, 64-64 networks
# (the +preset=ear_author settings keep their own 400-300), the project's defaults of the time
# (+preset=defaults_v2: the LayerNorm + SiLU critic, reward x 0.01, ...).
set -euo pipefail
cd "$(dirname "$0")/../../.."
OUT="${OUT:-/tmp/hopper-v4-v2}"   # outside the checkout: outputs/ is laid anew every session
read -r -a TRAIN_ARGS <<< "${TRAIN_OVERRIDES:-}"   # extra Hydra overrides (the tests shrink the budget)
export WANDB_MODE="${WANDB_MODE:-disabled}"
setting="${1:?setting: one of the case names below}"
first="${2:?first seed, or a comma-separated seed list}"
if [[ "$first" == *,* ]]; then
  if [[ $# -ne 2 || ! "$first" =~ ^[0-9]+(,[0-9]+)+$ ]]; then
    echo "bad seed list '${*:2}': give integers joined by commas and no last seed, e.g. $0 $setting 3,7" >&2
    exit 2
  fi
  seeds="[$first]"   # a list: the seeds left over when a job of a range was lost (seed-vectorised alike)
else
  last="${3:?last seed (or give one comma-separated seed list instead of first and last)}"
  if (( first > last )); then echo "first seed $first is after last seed $last" >&2; exit 2; fi
  seeds="[$(seq -s, "$first" "$last")]"
fi

# the defaults of their time (+preset=defaults_v2: 400-300 nets, LayerNorm critic, reward x 0.01, ...), written
# out so that the recorded runs rebuild unchanged; +preset=ear_author settings name their own preset instead
V2=(+preset=defaults_v2)
COMMON=(env=Hopper-v4 alpha=0.1 train.total_frames=500000 train.eval_every=50000 train.eval_episodes=5
        train.checkpoint_every=100000 logger=csv threads=1 "seeds=$seeds")
NET64=("network.actor_cells=[64,64]" "network.critic_cells=[64,64]")

group=train
case "$setting" in
  ddpg)            args=(algo=ddpg "${V2[@]}" "${NET64[@]}") ;;
  ar_ddpg_10)      args=(algo=ar_ddpg_10 "${V2[@]}" "${NET64[@]}") ;;
  ar_ddpg_1)       args=(algo=ar_ddpg algo.update_ratio=1 "${V2[@]}" "${NET64[@]}") ;;
  ear_ddpg)        args=(algo=ear_ddpg "${V2[@]}" "${NET64[@]}") ;;
  td3)             args=(algo=td3 "${V2[@]}" "${NET64[@]}") ;;
  ar_td3_1)        args=(algo=ar_td3 "${V2[@]}" "${NET64[@]}") ;;
  ear_td3)         args=(algo=ear_td3 "${V2[@]}" "${NET64[@]}") ;;
  ear_ddpg_author) args=(algo=ear_ddpg +preset=ear_author); group=train-author ;;
  ar_ddpg_1_author) args=(algo=ar_ddpg algo.update_ratio=1 +preset=ear_author); group=train-author ;;
  judge_ddpg)      args=(algo=ddpg "${V2[@]}" "${NET64[@]}"); group=judges ;;   # the DDPG family's judge: seed 100
  judge_td3)       args=(algo=td3 "${V2[@]}" "${NET64[@]}"); group=judges ;;    # the TD3 family's judge: seed 100
  *) echo "unknown setting '$setting' (see the case list in $0)" >&2; exit 2 ;;
esac

dir="$OUT/$group/$setting"
echo "[hopper-v4] $setting seeds $seeds -> $dir"
python run.py "${COMMON[@]}" "${args[@]}" "${TRAIN_ARGS[@]}" "hydra.run.dir=$dir"
