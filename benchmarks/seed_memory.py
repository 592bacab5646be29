"""Peak memory of a seed-stacked job with full replay buffers: does an S-seed Hopper job fit in 4 GiB?

    python benchmarks/seed_memory.py --seeds 8 --buffer 500000

Builds a real ``SeedStackTrainer`` (Hopper-v4, the default networks unless ``--cells``), collects
a few real batches, then fills every seed's buffer to ``--buffer`` transitions by repeating the
collected rows (what matters for memory is the shape, not the values), runs updates, evaluates
once and writes every seed's checkpoint (each seed's rows are copied into a single-seed buffer
while it is saved). Prints the process's peak resident memory (``VmHWM``) after each phase.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")

import torch

from torchrl_robust.config import compose_config
from torchrl_robust.trainers.seed_stack import SeedStackTrainer


def peak_mib() -> float:
    """The process's peak resident set size so far, in MiB (Linux ``/proc/self/status``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--buffer", type=int, default=500_000, help="transitions per seed")
    parser.add_argument("--algo", default="ear_ddpg")
    parser.add_argument("--cells", default=None, help="e.g. 64-64 (default: the config's networks)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    sized = []
    if args.cells:
        widths = "[" + args.cells.replace("-", ",") + "]"
        sized = [f"network.actor_cells={widths}", f"network.critic_cells={widths}"]
    cfg = compose_config(
        [
            f"algo={args.algo}",
            f"seeds=[{','.join(map(str, range(args.seeds)))}]",
            f"optim.buffer_size={args.buffer}",
            "logger=none",
            "train.init_random_frames=500",
            "train.total_frames=100000000",
            "train.eval_episodes=1",
            *sized,
        ]
    )
    phases = {"built": None}
    work = Path(tempfile.mkdtemp(prefix="seed_memory_"))
    trainer = SeedStackTrainer(cfg, work)
    phases["built"] = peak_mib()
    collector = trainer.make_collector()
    batches = iter(collector)
    rows = []
    while trainer.state.frames < 1000:
        data = next(batches)
        rows.append(data.transpose(0, 1).contiguous())
        trainer.step(data, collector, 0.0)
    phases["collected 1k frames"] = peak_mib()
    block = torch.cat(rows, 0)
    while len(trainer.buffer) < args.buffer:
        trainer.buffer.extend(block[: args.buffer - len(trainer.buffer)])
    phases[f"buffers full ({args.buffer} per seed)"] = peak_mib()
    for _ in range(4):
        trainer.step(next(batches), collector, 0.0)
    phases["updates"] = peak_mib()
    trainer.run_evaluation()
    phases["evaluation"] = peak_mib()
    trainer.save_checkpoint()
    phases["checkpoint written"] = peak_mib()
    collector.shutdown()
    disk = sum(f.stat().st_size for f in work.rglob("*") if f.is_file()) / 2**20
    print(f"{args.algo}, {args.seeds} seeds, buffer {args.buffer} per seed, nets {args.cells or 'default'}")
    for name, mib in phases.items():
        print(f"  peak RSS after {name:32s} {mib:8.0f} MiB")
    print(f"  checkpoints on disk: {disk:.0f} MiB")
    if args.out:
        payload = {"args": vars(args) | {"out": None}, "peak_mib": phases, "disk_mib": disk}
        args.out.write_text(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
