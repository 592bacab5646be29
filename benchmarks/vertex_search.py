"""Vertex-search micro-benchmark: time and peak memory per call, by action dimension, batch and strategy.

    python benchmarks/vertex_search.py --dims 3,6,8,12,17 --batches 1,256

Critic: the trainer's default (400-300 SiLU MLP) on a random observation of
Hopper's size. Each configuration runs in a fresh subprocess so its peak RSS
(``VmHWM`` after resetting it via ``/proc/self/clear_refs``) is its own; times are
the median over repeats after a warm-up call. One critic forward at the same
batch is timed beside it for scale. With ``--device cuda`` the times are synchronised
and the peak is the CUDA allocator's (``torch.cuda.max_memory_allocated``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _peak_rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _reset_peak() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def measure(n: int, batch: int, search: str, repeats: int, factored: str, device: str = "cpu") -> dict:
    import torch
    from tensordict import TensorDict
    from torchrl.data import Bounded

    from torchrl_robust import VertexAdversaryModule
    from torchrl_robust.config import NetworkConfig
    from torchrl_robust.trainers.factories import make_critic

    torch.set_num_threads(1)
    cuda = device.startswith("cuda")
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    critic = make_critic(NetworkConfig())
    spec = Bounded(-torch.ones(n), torch.ones(n))
    td = TensorDict({"observation": torch.randn(batch, 11), "action": spec.rand((batch,))}, [batch])
    critic(td.clone())  # materialise the lazy layers, then move
    critic, spec, td = critic.to(device), spec.to(device), td.to(device)
    fac = None if factored == "auto" else factored == "on"
    adv = VertexAdversaryModule(critic, spec, 0.1, search, max_vertices=2**17, factored=fac)
    adv(td.clone())
    with torch.no_grad():
        critic(td.clone())
    sync()
    _reset_peak()
    base = _peak_rss_mb()
    if cuda:
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated() / 2**20
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        adv(td.clone())
        sync()
        times.append(time.perf_counter() - t)
    peak = (torch.cuda.max_memory_allocated() / 2**20 if cuda else _peak_rss_mb()) - base
    fwd = []
    with torch.no_grad():
        for _ in range(max(3, repeats)):
            t = time.perf_counter()
            critic(td.clone())
            sync()
            fwd.append(time.perf_counter() - t)
    return {
        "N": n,
        "vertices": 2**n,
        "batch": batch,
        "search": search,
        "factored": adv.factored,
        "ms_per_call": 1e3 * statistics.median(times),
        "critic_forward_ms": 1e3 * statistics.median(fwd),
        "peak_extra_rss_mb": peak,  # CUDA allocator peak on a CUDA device
        "device": device,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", default="3,6,8,12,17")
    parser.add_argument("--batches", default="1,256")
    parser.add_argument("--searches", default="exhaustive,sign")
    parser.add_argument("--factored", default="auto", choices=["auto", "on", "off"])
    parser.add_argument("--max-exhaustive", type=int, default=12, help="skip exhaustive above this N")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--_one", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args._one:
        n, batch, search, repeats = args._one.split(":")
        print(json.dumps(measure(int(n), int(batch), search, int(repeats), args.factored, args.device)))
        return
    rows = []
    for n in map(int, args.dims.split(",")):
        for batch in map(int, args.batches.split(",")):
            for search in args.searches.split(","):
                if search == "exhaustive" and n > args.max_exhaustive:
                    continue
                repeats = 20 if 2**n * batch < 50_000 else 3
                cmd = [
                    sys.executable,
                    __file__,
                    "--factored",
                    args.factored,
                    "--device",
                    args.device,
                    "--_one",
                    f"{n}:{batch}:{search}:{repeats}",
                ]
                env = {**os.environ, "RL_WARNINGS": "False"}
                out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
                row = json.loads(out.strip().splitlines()[-1])
                rows.append(row)
                print(
                    f"N={row['N']:2d} batch={row['batch']:3d} {row['search']:10s} "
                    f"factored={row['factored']!s:5s} {row['ms_per_call']:9.2f} ms/call  "
                    f"({row['ms_per_call'] / row['critic_forward_ms']:7.1f}x "
                    f"one forward)  peak +{row['peak_extra_rss_mb']:.0f} MiB",
                    flush=True,
                )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
