"""Where one update's time goes: the trainer's update split into its parts, beside Stable-Baselines3's.

    python benchmarks/profile_update.py --cases td3,ddpg,sb3_td3,sb3_ddpg --updates 300 --rounds 3 \
        --out benchmarks/results_profile_update_cpu.json

Each case is a real trainer (``train_speed.TrainerCase``: the composed defaults, a replay buffer filled with
``--warmup`` random frames) or Stable-Baselines3's model at the same settings (``reference_parity.make_sb3``).
The cases then take ``--updates`` gradient steps on sampled batches, no env steps, in interleaved rounds, with
each part of the step timed by a wrapper (``time.perf_counter``, one torch thread): the batch draw, the
critic's loss forward, the actor's, the backward, each optimiser's step, the target update and what is
left (the trainer's bookkeeping). SB3's parts are its own: ``critic`` (the target, both critics' forward,
backward and Adam step), ``actor`` (the delayed actor step), ``polyak`` and the rest of ``train``.

``--torch-profile`` also prints the torch profiler's table of the 25 ops with the most self CPU time for
each case (one round, after the timed ones).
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
from collections import defaultdict
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_speed import CASES, TrainerCase

PARTS = ("sample", "loss_value", "loss_actor", "backward", "adam_critic", "adam_actor", "target", "other")


def _timed(times: dict[str, float], name: str, fn):
    def wrapper(*args, **kwargs):
        started = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            times[name] += time.perf_counter() - started

    return wrapper


@contextlib.contextmanager
def _timed_backward(times: dict[str, float]):
    """``Tensor.backward`` timed into ``times["backward"]`` inside the block (both sides call it so)."""
    backward = torch.Tensor.backward
    torch.Tensor.backward = _timed(times, "backward", backward)
    try:
        yield
    finally:
        torch.Tensor.backward = backward


class ProjectUpdates:
    """The project's trainer, its update's parts wrapped in timers."""

    def __init__(self, case: str, args, workdir: Path, overrides: list[str]) -> None:
        self.case = TrainerCase([*CASES[case], *overrides], args, workdir)
        trainer = self.case.trainer
        self.trainer = trainer
        self.times: dict[str, float] = defaultdict(float)
        loss = trainer.loss
        # instance attributes shadow the methods for this process only: the timed parts of one update
        loss.loss_value = _timed(self.times, "loss_value", loss.loss_value)
        loss.loss_actor = _timed(self.times, "loss_actor", loss.loss_actor)
        for name, opt in trainer.optimisers.items():
            opt.step = _timed(self.times, f"adam_{name}", opt.step)
        trainer.target_updater.step = _timed(self.times, "target", trainer.target_updater.step)

    def run(self, updates: int) -> tuple[float, dict[str, float]]:
        from torchrl_robust.trainers.factories import sample_batch

        times, trainer = self.times, self.trainer
        times.clear()
        with _timed_backward(times):
            started = time.perf_counter()
            for _ in range(updates):
                tick = time.perf_counter()
                sample = sample_batch(trainer.buffer).to(trainer.device)
                times["sample"] += time.perf_counter() - tick
                trainer.update(sample)
            total = time.perf_counter() - started
        parts = dict(times)
        parts["other"] = total - sum(parts.values())
        return total, parts

    def close(self) -> None:
        self.case.close()


class SB3Updates:
    """Stable-Baselines3's TD3 / DDPG ``train`` at the field's settings, its parts wrapped in timers."""

    def __init__(self, kind: str, args) -> None:
        import gymnasium as gym
        from reference_parity import make_sb3
        from stable_baselines3.common import utils

        env = gym.make(args.env)
        self.model = make_sb3(kind.removeprefix("sb3_"), env, seed=0, learning_starts=args.warmup)
        self.model.learn(args.warmup + 50)  # fills the buffer as the trainer's warm-up does
        self.times: dict[str, float] = defaultdict(float)
        policy = self.model.policy
        policy.critic.optimizer.step = _timed(self.times, "adam_critic", policy.critic.optimizer.step)
        policy.actor.optimizer.step = _timed(self.times, "adam_actor", policy.actor.optimizer.step)
        import stable_baselines3.td3.td3 as td3_module

        # train() calls the module's polyak_update: this case's timer goes in for its own rounds only
        self._module, self._polyak = td3_module, utils.polyak_update
        self._timed_polyak = _timed(self.times, "target", utils.polyak_update)
        buffer = self.model.replay_buffer
        buffer.sample = _timed(self.times, "sample", buffer.sample)

    def run(self, updates: int) -> tuple[float, dict[str, float]]:
        times = self.times
        times.clear()
        self._module.polyak_update = self._timed_polyak
        try:
            with _timed_backward(times):
                started = time.perf_counter()
                self.model.train(gradient_steps=updates, batch_size=self.model.batch_size)
                total = time.perf_counter() - started
        finally:
            self._module.polyak_update = self._polyak
        parts = dict(times)
        parts["other"] = total - sum(parts.values())  # the losses' forwards and SB3's bookkeeping
        return total, parts

    def close(self) -> None:
        self.model.get_env().close()


def _profile_table(case, updates: int) -> str:
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        case.run(updates)
    return prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=25)


def main() -> None:
    """Parses the command line, times the cases in interleaved rounds, prints and writes the table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", default="Hopper-v4")
    parser.add_argument(
        "--cases",
        default="td3,ddpg,sb3_td3,sb3_ddpg",
        help="train_speed case names or sb3_td3 / sb3_ddpg; <case>:<override>;<override> adds overrides",
    )
    parser.add_argument("--updates", type=int, default=300, help="gradient steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1000, help="random frames in the buffer first")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--override", action="append", default=[], help="extra Hydra override (repeatable)")
    parser.add_argument("--torch-profile", action="store_true", help="print the torch profiler's op table")
    parser.add_argument("--out", default=None, help="JSON output path")
    args = parser.parse_args()
    args.device = "cpu"
    torch.set_num_threads(args.threads)
    names = [c.strip() for c in args.cases.split(",") if c.strip()]
    for name in names:
        base, _, extra = name.partition(":")
        if base not in CASES and base not in ("sb3_td3", "sb3_ddpg"):
            parser.error(f"unknown case {base!r}: one of {', '.join([*CASES, 'sb3_td3', 'sb3_ddpg'])}")
        if extra and base.startswith("sb3_"):
            parser.error(f"{name}: Stable-Baselines3's cases take no overrides")

    def build(name: str, tmp: Path):
        base, _, extra = name.partition(":")
        if base.startswith("sb3_"):
            return SB3Updates(base, args)
        overrides = [*(o for o in extra.split(";") if o), *args.override]
        return ProjectUpdates(base, args, tmp / f"case{names.index(name)}", overrides)

    with tempfile.TemporaryDirectory() as tmp:
        cases = {n: build(n, Path(tmp)) for n in names}
        for case in cases.values():
            case.run(20)  # the first steps (allocator, caches) untimed
        rounds = {n: [] for n in names}
        for _ in range(args.rounds):
            for n, case in cases.items():
                rounds[n].append(case.run(args.updates))
        tables = {n: _profile_table(c, args.updates) for n, c in cases.items()} if args.torch_profile else {}
        for case in cases.values():
            case.close()
    rows = []
    for n in names:
        totals = [t for t, _ in rounds[n]]
        best = totals.index(statistics.median(totals)) if len(totals) % 2 else 0
        ms = {p: 1000 * rounds[n][best][1].get(p, 0.0) / args.updates for p in PARTS}
        rows.append({"case": n, "ms_per_update": 1000 * statistics.median(totals) / args.updates,
                     "ms_per_update_rounds": [1000 * t / args.updates for t in totals],
                     "parts_ms": ms})  # fmt: skip
    ref = {r["case"]: r["ms_per_update"] for r in rows}
    for r in rows:
        peer = "sb3_td3" if "td3" in r["case"] else "sb3_ddpg"
        own = not r["case"].startswith("sb3")
        r["ratio_to_sb3"] = r["ms_per_update"] / ref[peer] if peer in ref and own else None
    width = max(len(n) for n in names) + 1
    header = f"{'case':<{width}s} {'ms/update':>9s} {'/SB3':>5s} " + " ".join(f"{p:>11s}" for p in PARTS)
    print(f"{args.env}, cpu, {args.threads} thread(s), {args.rounds} rounds x {args.updates} updates")
    print(header)
    for r in rows:
        ratio = f"{r['ratio_to_sb3']:.2f}" if r["ratio_to_sb3"] else "-"
        print(f"{r['case']:<{width}s} {r['ms_per_update']:>9.2f} {ratio:>5s} "
              + " ".join(f"{r['parts_ms'][p]:>11.2f}" for p in PARTS))  # fmt: skip
    for n, table in tables.items():
        print(f"\n== {n}\n{table}")
    if args.out:
        meta = {"env": args.env, "threads": args.threads, "updates": args.updates, "rounds": args.rounds,
                "warmup": args.warmup, "overrides": args.override, "torch": torch.__version__,
                "machine": f"{platform.machine()} {torch.get_num_threads()} thread(s)"}  # fmt: skip
        Path(args.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
