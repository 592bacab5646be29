"""One lever's saving per update, on the same trainer in one process: the code with it, and without.

    python benchmarks/lever_ab.py --lever bound --blocks 8 --updates 25 \
        --out benchmarks/results_bound_ab_cpu.json
    python benchmarks/lever_ab.py --lever actor_q2 --cases td3,ar_td3_1,ear_td3 --blocks 8 --updates 25 \
        --out benchmarks/results_actor_q2_ab_cpu.json

Each case is a real trainer at ``run.py``'s defaults (Hopper-v4, one torch thread, a buffer of 1,000 random
frames). The two variants run in the same process on the same trainer, in alternating blocks of
``--updates`` gradient steps (the order flips every block), so the VM's drift from minute to minute falls
on both. The ratio is the median over blocks of with / without. The levers (both compute the same numbers
to the bit: ``tests/test_bound.py``, ``tests/test_td3.py``):

- ``bound``: *bound* is the code as it is; *swapped* patches the losses' ``bound_or_swapped`` /
  ``bound_copies`` so that every parameter set is swapped into its network for each call (the code before
  the copies).
- ``actor_q2``: *q1_only* is the TD3 family's loss as the algorithms build it
  (``actor_values_of_all_critics=False``: the actor step runs Q1 only); *all_critics* also runs Q2 for the
  actor step's metadata, as ``TD3Loss`` does.

This is a benchmark, not a test: it prints numbers and writes JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from torchrl_robust.config import compose_config
from torchrl_robust.objectives import robust_ddpg, robust_sac, robust_td3
from torchrl_robust.trainers.trainer import Trainer

CASES = {
    "ddpg": ["algo=ddpg"],
    "ar_ddpg_1": ["algo=ar_ddpg", "algo.update_ratio=1"],
    "ear_ddpg": ["algo=ear_ddpg"],
    "td3": ["algo=td3"],
    "ar_td3_1": ["algo=ar_td3", "algo.update_ratio=1"],
    "ear_td3": ["algo=ear_td3"],
    "sac": ["algo=sac"],
    "ar_sac_1": ["algo=ar_sac", "algo.update_ratio=1"],
    "ear_sac": ["algo=ear_sac"],
}
_PATCHED = {
    module: {
        name: getattr(module, name) for name in ("bound_or_swapped", "bound_copies") if hasattr(module, name)
    }
    for module in (robust_ddpg, robust_td3, robust_sac)
}


@contextlib.contextmanager
def _swapped(loss, name, network, params):
    with params.to_module(network, preserve_module_state=False):
        yield network


def _use_bound(trainer: Trainer, on: bool) -> None:
    for module, names in _PATCHED.items():
        for name, original in names.items():
            swapped = _swapped if name == "bound_or_swapped" else (lambda *args, **kwargs: None)
            setattr(module, name, original if on else swapped)


def _q1_only(trainer: Trainer, on: bool) -> None:
    if not hasattr(trainer.loss, "actor_values_of_all_critics"):
        raise SystemExit(
            f"--lever actor_q2 is a TD3-family lever; {trainer.algorithm.label} has no such switch"
        )
    trainer.loss.actor_values_of_all_critics = not on


# lever: (the variant with it, the variant without, the switch)
LEVERS = {"bound": ("bound", "swapped", _use_bound), "actor_q2": ("q1_only", "all_critics", _q1_only)}


def main() -> None:
    """Builds each case's trainer, times the alternating blocks and prints the table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--lever", choices=list(LEVERS), default="bound")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--blocks", type=int, default=8)
    parser.add_argument("--updates", type=int, default=25, help="gradient steps per block and variant")
    parser.add_argument("--out", default=None, help="JSON output path")
    args = parser.parse_args()
    names = args.cases.split(",")
    if unknown := [n for n in names if n not in CASES]:
        parser.error(f"unknown case(s) {unknown}; choose from {list(CASES)}")
    torch.set_num_threads(1)
    with_, without, switch = LEVERS[args.lever]
    trainers = {}
    for name in names:
        cfg = compose_config(
            [*CASES[name], "env=Hopper-v4", "threads=1", "logger=none", "train.eval_every=0"]
        )
        trainer = Trainer(cfg, Path(tempfile.mkdtemp()))
        trainer.buffer.extend(trainer.env.rollout(1000, break_when_any_done=False).reshape(-1))
        for on in (True, False):  # warm both paths (the copies are built on first use)
            switch(trainer, on)
            for _ in range(20):
                trainer.update(trainer.buffer.sample())
        trainers[name] = trainer
    ms = {name: {with_: [], without: []} for name in names}
    for block in range(args.blocks):
        for name, trainer in trainers.items():
            for on in (True, False) if block % 2 == 0 else (False, True):
                switch(trainer, on)
                started = time.perf_counter()
                for _ in range(args.updates):
                    trainer.update(trainer.buffer.sample())
                ms[name][with_ if on else without].append(
                    (time.perf_counter() - started) / args.updates * 1e3
                )
    for trainer in trainers.values():
        switch(trainer, True)  # the code as it is
    rows = []
    print(
        f"Hopper-v4, cpu, 1 thread, lever {args.lever}: "
        f"{args.blocks} alternating blocks x {args.updates} updates"
    )
    print(f"{'case':10s} {with_ + ' ms':>14s} {without + ' ms':>14s} {'ratio':>6s}  per-block range")
    for name in names:
        ratios = [b / s for b, s in zip(ms[name][with_], ms[name][without], strict=True)]
        row = {
            "case": name,
            f"{with_}_ms": statistics.median(ms[name][with_]),
            f"{without}_ms": statistics.median(ms[name][without]),
            "ratio": statistics.median(ratios),
            "ratio_range": [min(ratios), max(ratios)],
            f"{with_}_ms_blocks": ms[name][with_],
            f"{without}_ms_blocks": ms[name][without],
        }
        rows.append(row)
        print(
            f"{name:10s} {row[with_ + '_ms']:14.2f} {row[without + '_ms']:14.2f} {row['ratio']:6.3f}  "
            f"[{min(ratios):.3f}, {max(ratios):.3f}]"
        )
    if args.out:
        meta = {
            "lever": args.lever,
            "env": "Hopper-v4",
            "threads": 1,
            "blocks": args.blocks,
            "updates": args.updates,
            "torch": torch.__version__,
            "machine": f"{platform.machine()} {platform.python_version()}",
            "command": " ".join(sys.argv),
        }
        Path(args.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
