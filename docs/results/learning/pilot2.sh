#!/usr/bin/env bash
# The defaults pilot, second round (issue 12): the chosen default with EAR-trained policies, TD3 with the
# LayerNorm critic, and TD3 at Fujimoto et al.'s own settings (does anything hop at 64-64 in 200k frames?).
#   bash docs/results/learning/pilot2.sh [train|report]
# Same budget and evaluation as pilot.sh: Hopper-v4, 64-64 networks, 200k frames, seeds 0-2, alpha = 0.1,
# 10 nominal and 10 attacked episodes on the same env seeds at the end; nothing is selected.
#   ear_ddpg_ln   EAR-DDPG on the project's default (LayerNorm critic), trained at alpha = 0.1
#   td3_ln        TD3 with the LayerNorm critic (the default critic since pilot 1)
#   td3_fujimoto  TD3 at the TD3 paper's settings: reward x 1, lr 3e-4 both, batch 256, 25k random frames
#                 (plain critic, as the paper's)
set -euo pipefail
cd "$(dirname "$0")/../../.."
OUT="${OUT:-outputs/learning-pilot2}"   # outside git; the small files are copied into record2/
export WANDB_MODE="${WANDB_MODE:-disabled}"
stage="${1:-all}"
COMMON=(+preset=defaults_v2 env=Hopper-v4 alpha=0.1 "network.actor_cells=[64,64]" "network.critic_cells=[64,64]"
        train.total_frames=200000 train.eval_every=50000 train.checkpoint_every=50000
        train.eval_episodes=10 logger=csv threads=1 "seeds=[0,1,2]")

if [[ $stage == train || $stage == all ]]; then
  # one seed-stacked job per variant (seeds=[0,1,2]: the 3 seeds in one process, issue 15), 3 jobs side by
  # side; seed s of variant v lands in $OUT/v/seed-s/, as a single run with seed=s would
  python run.py "${COMMON[@]}" algo=ear_ddpg network.critic_layer_norm=true "hydra.run.dir=$OUT/ear_ddpg_ln" &
  python run.py "${COMMON[@]}" algo=td3 network.critic_layer_norm=true "hydra.run.dir=$OUT/td3_ln" &
  python run.py "${COMMON[@]}" algo=td3 network.critic_layer_norm=false env.reward_scale=1.0 \
    optim.actor_lr=3e-4 optim.critic_lr=3e-4 optim.batch_size=256 train.init_random_frames=25000 \
    "hydra.run.dir=$OUT/td3_fujimoto" &
  wait
fi

if [[ $stage == report || $stage == all ]]; then
  python docs/results/learning/pilot_table.py "$OUT" --record docs/results/learning/record2 \
    --out docs/results/learning/pilot2.json
fi
