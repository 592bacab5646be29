#!/usr/bin/env bash
# The defaults pilot of docs/results/learning/ (issue 12): which base learner gives calibrated critics?
#   bash docs/results/learning/pilot.sh [train|report]
# Hopper-v4, 64-64 networks (smaller than the 400-300 default, to fit the CPU budget), 200k frames,
# seeds 0-2, alpha = 0.1 (the evaluation attack's strength; DDPG and TD3 train at alpha = 0):
#   ddpg       the defaults before this pilot (the EAR author's settings: +preset=ear_author at 64-64)
#   ddpg_ln    the same with a LayerNorm critic (network.critic_layer_norm=true; Tessler's critic)
#   td3        the TD3 base (twin critics, clipped double-Q, target smoothing, policy delay 2)
# (network.critic_layer_norm is written out: the pilot made true the default afterwards.)
# Every run is evaluated at its end on 10 nominal episodes and 10 under the worst-vertex attack at
# alpha = 0.1 with the same env seeds (train.eval_episodes=10): result.json holds the return, the
# critic's calibration (final_q_bias_ratio) and the attack's paired drop. Nothing is selected.
set -euo pipefail
cd "$(dirname "$0")/../../.."
OUT="${OUT:-outputs/learning-pilot}"   # outside git; the small files are copied into record/
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:-all}"
COMMON=(+preset=defaults_v2 env=Hopper-v4 alpha=0.1 "network.actor_cells=[64,64]" "network.critic_cells=[64,64]"
        train.total_frames=200000 train.eval_every=50000 train.checkpoint_every=50000
        train.eval_episodes=10 logger=csv seed=0,1,2)

if [[ $stage == train || $stage == all ]]; then
  # the three variants side by side (3 processes on this 2-core machine), seeds in sequence within each
  python run.py -m "${COMMON[@]}" algo=ddpg network.critic_layer_norm=false "hydra.sweep.dir=$OUT/ddpg" \
    'hydra.sweep.subdir=seed-${seed}' &
  python run.py -m "${COMMON[@]}" algo=ddpg network.critic_layer_norm=true "hydra.sweep.dir=$OUT/ddpg_ln" \
    'hydra.sweep.subdir=seed-${seed}' &
  python run.py -m "${COMMON[@]}" algo=td3 network.critic_layer_norm=false "hydra.sweep.dir=$OUT/td3" \
    'hydra.sweep.subdir=seed-${seed}' &
  wait
fi

if [[ $stage == report || $stage == all ]]; then
  python docs/results/learning/pilot_table.py "$OUT" --record docs/results/learning/record \
    --out docs/results/learning/pilot.json
fi
