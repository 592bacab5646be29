#!/usr/bin/env bash
# Issue 5's GPU table in one invocation (budget: under 10 minutes on one H100/H200):
#   bash benchmarks/gpu_table.sh            # writes $OUT (default benchmarks/) results_*_cuda.json
# Times DDPG, AR-DDPG 10:1 and 1:1 (extra) and EAR-DDPG through the real trainer on Hopper-v4, eager
# and compiled (compile=reduce-overhead: torch.compile + CUDA graphs for the update), interleaved in
# the same rounds, then the vertex-search micro-benchmark on CUDA.
# The lent machines hold torch but not torchrl/tensordict/gymnasium/mujoco/hydra: carry wheels made
# by benchmarks/gpu_wheels.sh (folder .whl, git-ignored through .git/info/exclude).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${OUT:-benchmarks}"
if [[ -d .whl ]]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --no-build-isolation \
    --target /tmp/site .whl/*
  export PYTHONPATH="/tmp/site:$PWD"
else
  export PYTHONPATH="$PWD"
fi
export PYTHONUNBUFFERED=1 WANDB_MODE=disabled MUJOCO_GL=egl
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu_card.txt"
python3 -c "import torch, torchrl, tensordict; print(torch.__version__, torchrl.__version__, tensordict.__version__)"
timeout 420 python3 benchmarks/train_speed.py --env Hopper-v4 --device cuda --threads 4 \
  --frames-per-round 1000 --rounds 3 --cases ddpg,ar_10_extra,ar_1_extra,ear,floor \
  --compile reduce-overhead --out "$OUT/results_hopper_cuda.json"
timeout 120 python3 benchmarks/vertex_search.py --device cuda --dims 3,6,8,12,17 --batches 1,256 \
  --out "$OUT/results_vertex_cuda.json"
