"""Table-1-style training cost through the real trainer, interleaved rounds within one invocation.

    python benchmarks/train_speed.py --env Hopper-v4 --frames-per-round 1000 --rounds 3

Each case is a real ``Trainer`` (same networks, batch, optimisers and schedule as
``run.py``) that first collects ``--warmup`` random frames, then the cases take
turns: every round runs ``--frames-per-round`` learning frames (collection + one
gradient step per frame) of each case in sequence, so machine noise hits all cases
alike. A hand-written PyTorch DDPG loop with the same nets, batch and optimiser
("floor") runs in the same rounds. Prints a table of seconds per 1,000 steps
(median and range over rounds), ratios to AR-DDPG(1:1, extra) and to DDPG, and
the update share; writes the same as JSON.

A case is ``<name>[@<cells>][/s<S>]``: ``ddpg@64-64`` is DDPG with 64-64 networks (the floor's
too: ``floor@64-64``), ``ear@64-64/s8`` is EAR-DDPG with 8 seeds stacked in one process
(``seeds=[0..7]``, :mod:`torchrl_robust.trainers.seed_stack`). A stacked case's seconds per
1,000 steps are per job step (one step of every seed); ``seed-steps/s`` counts ``S`` per step,
and ``gain`` is that over the single-seed case of the same algorithm and size. ``--suite seeds``
times the throughput table of ``benchmarks/README.md`` (64-64 single, floor, S = 1, 4, 8; and
the default size's single and floor); ``--suite study_jobs`` every training setting of the Hopper-v4
study (``docs/results/hopper-v4/train.sh``: 64-64, ``+preset=defaults_v2``) at S = 1, 2 and 4, for
sizing its jobs.

``--compile default|reduce-overhead`` adds a compiled twin of every case (``<case>+compiled``:
the trainer's ``compile=<mode>``, ``torch.compile`` of the hand-written update for the
floor), timed in the same rounds, with its ratio to the eager case; ``reduce-overhead``
replays CUDA graphs on ``--device cuda``. Compilation happens in the warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")

import torch
from handwritten_ddpg import HandwrittenDDPG

from torchrl_robust.config import compose_config
from torchrl_robust.trainers.seed_stack import SeedStackTrainer
from torchrl_robust.trainers.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "ddpg": ["algo=ddpg"],
    "ar_10_extra": ["algo=ar_ddpg", "algo.update_ratio=10", "algo.schedule=extra"],
    "ar_1_extra": ["algo=ar_ddpg", "algo.update_ratio=1", "algo.schedule=extra"],
    "ar_10_alternate": ["algo=ar_ddpg", "algo.update_ratio=10", "algo.schedule=alternate"],
    "ar_1_alternate": ["algo=ar_ddpg", "algo.update_ratio=1", "algo.schedule=alternate"],
    "ear": ["algo=ear_ddpg", "algo.search=exhaustive"],
    "ear_sign": ["algo=ear_ddpg", "algo.search=sign"],
    "td3": ["algo=td3"],
    "ar_td3_1": ["algo=ar_td3", "algo.update_ratio=1", "algo.schedule=extra"],
    "ear_td3": ["algo=ear_td3", "algo.search=exhaustive"],
    "sac": ["algo=sac"],
    "ar_sac_1": ["algo=ar_sac", "algo.update_ratio=1", "algo.schedule=extra"],
    "ear_sac": ["algo=ear_sac", "algo.search=exhaustive"],
}
# Stable-Baselines3's TD3 / DDPG at the field's settings (reference_parity.SETTINGS, run.py's defaults), the
# `reference` extra: the peer the project's TD3 / DDPG cases are compared with (ratio_to_sb3)
SB3_CASES = ("sb3_td3", "sb3_ddpg")
# the cases of the Hopper-v4 study's training settings (docs/results/hopper-v4/train.sh: ddpg,
# ar_ddpg_10, ar_ddpg_1, ear_ddpg, td3, ar_td3_1, ear_td3, in that order)
STUDY_CASES = ("ddpg", "ar_10_extra", "ar_1_extra", "ear", "td3", "ar_td3_1", "ear_td3")


SUITES = {
    "seeds": [
        "ddpg@64-64", "floor@64-64", "ddpg@64-64/s1", "ddpg@64-64/s4", "ddpg@64-64/s8",
        "ear@64-64", "ear@64-64/s1", "ear@64-64/s4", "ear@64-64/s8", "ddpg", "floor",
    ],
    # what a study job of each setting costs at S = 1, 2, 4 seeds per job, beside ddpg@64-64/s1 (the
    # 30-second probe DESIGN.md sizes a session's jobs with): the planning table of the study's DESIGN.md; no
    # unstacked case, as the study's jobs are all stacked (the gain column stays empty)
    "study_jobs": [f"{case}@64-64/s{s}" for case in STUDY_CASES for s in (1, 2, 4)],
}  # fmt: skip
# overrides a suite adds before --override's: the study trained at the defaults of its time (train.sh)
SUITE_OVERRIDES = {"study_jobs": ["+preset=defaults_v2"]}


def _settings(cfg) -> dict:
    """The cost-relevant settings of a composed config: the networks, the batch, the buffer, the schedule."""
    net = cfg.network
    return {
        "actor_cells": list(net.actor_cells), "critic_cells": list(net.critic_cells),
        "critic_activation": str(net.critic_activation), "critic_layer_norm": bool(net.critic_layer_norm),
        "batch_size": cfg.optim.batch_size, "buffer_size": cfg.optim.buffer_size,
        "frames_per_batch": cfg.train.frames_per_batch, "utd_ratio": cfg.train.utd_ratio,
    }  # fmt: skip


def parse_case(spec: str) -> tuple[str, tuple[int, ...] | None, int | None]:
    """``"ear@64-64/s8"`` -> ``("ear", (64, 64), 8)``; size and seeds are optional."""
    rest, _, seeds = spec.partition("/s")
    name, _, cells = rest.partition("@")
    return name, tuple(int(c) for c in cells.split("-")) if cells else None, int(seeds) if seeds else None


def _single(spec: str) -> str:
    """The single-seed case a stacked case is compared with (``ear@64-64/s8`` -> ``ear@64-64``)."""
    return spec.partition("/s")[0]


def _twin(reference: str, case: str) -> str:
    """``reference`` at the size, seeds and mode of ``case``: ``ddpg@64-64/s8`` for ``ear@64-64/s8``."""
    kind = re.match(r"[a-z0-9_]+", case).group(0)
    return reference + case[len(kind) :]


def _sb3_twin(case: str) -> str | None:
    """The SB3 case a project case is compared with: ``sb3_td3`` (TD3 family) or ``sb3_ddpg`` (DDPG's)."""
    kind, cells, seeds = parse_case(case.partition("+")[0])
    if cells or seeds or kind in SB3_CASES or kind == "floor" or "sac" in kind:
        return None  # SB3's cases run at its own settings, one seed, uncompiled
    return "sb3_td3" if "td3" in kind else "sb3_ddpg"


class SB3Case:
    """Stable-Baselines3's TD3 or DDPG at the field's settings, advanced and timed as a trainer case is.

    One gradient step after every frame (``train_freq=1``); ``advance`` continues ``learn`` and
    returns its seconds and those spent in SB3's ``train`` (its update). Needs the ``reference`` extra.
    """

    def __init__(self, kind: str, args) -> None:
        import gymnasium as gym
        from reference_parity import make_sb3

        self.model = make_sb3(
            kind.removeprefix("sb3_"), gym.make(args.env), seed=0, learning_starts=args.warmup
        )
        self.label = f"Stable-Baselines3 {kind.removeprefix('sb3_').upper()}"
        self.update_s = 0.0
        train = self.model.train

        def timed_train(*a, **kw):
            started = time.perf_counter()
            train(*a, **kw)
            self.update_s += time.perf_counter() - started

        self.model.train = timed_train
        self.model.learn(args.warmup + 50)  # the warm-up and the first updates, untimed, as the others'

    def advance(self, frames: int) -> tuple[float, float]:
        """``frames`` more env steps with one update each; returns (seconds, update seconds)."""
        started, update = time.perf_counter(), self.update_s
        self.model.learn(frames, reset_num_timesteps=False)
        return time.perf_counter() - started, self.update_s - update

    def close(self) -> None:
        self.model.get_env().close()


class TrainerCase:
    """A real trainer advanced a few learning frames at a time."""

    def __init__(
        self,
        overrides: list[str],
        args,
        workdir: Path,
        compile_mode: str = "none",
        cells: tuple[int, ...] | None = None,
        seeds: int | None = None,
    ) -> None:
        sized = []
        if cells:
            widths = "[" + ",".join(map(str, cells)) + "]"
            sized = [f"network.actor_cells={widths}", f"network.critic_cells={widths}"]
        if seeds:
            sized.append(f"seeds=[{','.join(map(str, range(seeds)))}]")
        self.num_seeds = seeds or 1
        cfg = compose_config(
            [
                *overrides,
                *sized,
                f"compile={compile_mode}",
                f"env={args.env}",
                f"device={args.device}",
                f"threads={args.threads}",
                "logger=none",
                f"train.init_random_frames={args.warmup}",
                "train.total_frames=100000000",
                "train.eval_every=0",
                *args.override,
            ]
        )
        self.trainer = SeedStackTrainer(cfg, workdir) if seeds else Trainer(cfg, workdir)
        # the study report's label, so a report can pair this case with its runs (evaluation.cost)
        self.label = self.trainer.algorithm.label
        self.collector = self.trainer.make_collector()
        self.batches = iter(self.collector)
        # fill the buffer and run the first updates before any timing
        self.advance(args.warmup + self.trainer.cfg.train.frames_per_batch)

    def advance(self, frames: int) -> tuple[float, float]:
        """Runs ``frames`` more frames; returns (seconds, update seconds) of the learning frames."""
        s = self.trainer.state
        t0, u0, f0 = s.learn_time, s.update_time, s.frames
        while s.frames - f0 < frames:
            tick = time.perf_counter()
            self.trainer.step(next(self.batches), self.collector, tick)
        return s.learn_time - t0, s.update_time - u0

    def close(self) -> None:
        self.collector.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Hopper-v4")
    parser.add_argument("--frames-per-round", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1000, help="random frames before timing")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--cases", default=",".join([*CASES, "floor"]), help="<name>[@<cells>][/s<S>], ...")
    parser.add_argument("--suite", choices=sorted(SUITES), default=None, help="a named set of cases")
    parser.add_argument(
        "--compile",
        default="none",
        choices=["none", "default", "reduce-overhead"],
        help="also time a compiled twin of every case (reduce-overhead: CUDA graphs on cuda)",
    )
    parser.add_argument("--override", action="append", default=[], help="extra Hydra override (repeatable)")
    parser.add_argument("--out", type=Path, default=None, help="JSON output path")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    args.override = [*SUITE_OVERRIDES.get(args.suite, []), *args.override]
    defaults = compose_config(list(args.override))  # what the cases are composed at, before their size
    batch = defaults.optim.batch_size
    if args.warmup < batch:  # the cases would time frames at which nothing learns yet
        parser.error(
            f"--warmup {args.warmup} is below the batch size ({batch}): warm up at least {batch} frames."
        )
    base_names = SUITES[args.suite] if args.suite else args.cases.split(",")
    known = {*CASES, "floor", *SB3_CASES}
    unknown = [n for n in base_names if parse_case(n)[0] not in known]
    if unknown:
        parser.error(f"unknown case(s) {unknown}; choose from {[*CASES, 'floor', *SB3_CASES]}")
    if sized := [n for n in base_names if parse_case(n)[0] in SB3_CASES and n not in SB3_CASES]:
        parser.error(
            f"{sized}: Stable-Baselines3's cases run at the field's settings only (no @size, /seeds)"
        )
    if args.override and any(parse_case(n)[0] in SB3_CASES for n in base_names):
        parser.error("--override changes the project's cases only: the SB3 cases would no longer match them")
    compiled = args.compile != "none"
    names = [v for n in base_names for v in ([n, f"{n}+compiled"] if compiled else [n])]
    work = Path(tempfile.mkdtemp(prefix="train_speed_"))
    cases = {}
    for name in names:
        base, _, twin = name.partition("+")
        mode = args.compile if twin else "none"
        kind, cells, seeds = parse_case(base)
        if kind in SB3_CASES:
            if twin:
                parser.error("--compile: Stable-Baselines3's cases have no compiled twin")
            cases[name] = SB3Case(kind, args)
        elif kind == "floor":
            # the trainer's settings (the defaults with --override), at the case's size
            cases[name] = HandwrittenDDPG(
                args.env,
                defaults,
                device=args.device,
                compile=mode != "none",
                warmup=args.warmup,
                cells=cells,
            )
        else:
            cases[name] = TrainerCase(
                CASES[kind], args, work / name.replace("/", "_"), compile_mode=mode, cells=cells, seeds=seeds
            )
    times = {n: [] for n in names}
    update_share = {n: [] for n in names}
    for _ in range(args.rounds):
        for name in names:
            seconds, update = cases[name].advance(args.frames_per_round)
            times[name].append(1000 * seconds / args.frames_per_round)
            update_share[name].append(update / seconds)
    for case in cases.values():
        case.close()
    median = {n: statistics.median(v) for n, v in times.items()}
    seeds_of = {n: getattr(cases[n], "num_seeds", 1) for n in names}
    seed_steps = {n: 1000 * seeds_of[n] / median[n] for n in names}
    rows = []
    for n in names:
        single = _single(n.partition("+")[0]) + n[len(n.partition("+")[0]) :]
        size = parse_case(n.partition("+")[0])[1]
        floor = "floor" + (f"@{'-'.join(map(str, size))}" if size else "") + n[len(n.partition("+")[0]) :]
        rows.append(
            {
                "case": n,
                "label": getattr(cases[n], "label", None),  # None: the hand-written floor
                "seeds": seeds_of[n],
                "seed_steps_per_s": seed_steps[n],
                "gain_over_single_seed": seed_steps[n] / seed_steps[single]
                if "/s" in n and single in seed_steps
                else None,
                # the floor is one seed: compared with single-seed cases only
                "ratio_to_floor": median[n] / median[floor]
                if floor in median and floor != n and "/s" not in n
                else None,
                "sec_per_1k_median": median[n],
                "sec_per_1k_min": min(times[n]),
                "sec_per_1k_max": max(times[n]),
                "rounds": times[n],
                # a compiled case is compared with the compiled references
                "ratio_to_ar_1_extra": median[n] / median[ar]
                if (ar := _twin("ar_1_extra", n)) in median
                else None,
                "ratio_to_ddpg": median[n] / median[dd] if (dd := _twin("ddpg", n)) in median else None,
                "ratio_to_sb3": median[n] / median[sb] if (sb := _sb3_twin(n)) in median else None,
                "update_share": statistics.median(update_share[n]),
                "ratio_to_eager": median[n] / median[n.partition("+")[0]] if "+" in n else None,
            }
        )
    meta = {
        "env": args.env,
        "device": args.device,
        "threads": args.threads,
        "frames_per_round": args.frames_per_round,
        "rounds": args.rounds,
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus".strip(),
        "torch": torch.__version__,
        "cuda": torch.cuda.get_device_name() if args.device == "cuda" else None,
        "overrides": args.override,
        "compile": args.compile,
        # what the cases were composed at (before their size): a table is only read at the defaults it ran
        "settings": _settings(defaults),
    }
    print(
        f"{args.env} on {meta['device']} ({meta['machine']}, {args.threads} thread(s)), "
        f"{args.rounds} rounds x {args.frames_per_round} frames"
    )
    print(
        f"{'case':22s} {'s/1k med':>9s} {'range':>15s} {'/AR1:1':>7s} {'/DDPG':>7s} {'/floor':>7s}"
        f" {'/SB3':>7s}"
        f" {'update':>7s} {'seed-steps/s':>12s} {'gain':>6s}" + (f" {'/eager':>7s}" if compiled else "")
    )

    def fmt(x):
        return f"{x:.2f}" if x else "-"

    for r in rows:
        print(
            f"{r['case']:22s} {r['sec_per_1k_median']:9.2f} "
            f"{r['sec_per_1k_min']:7.2f}-{r['sec_per_1k_max']:<7.2f}"
            f" {fmt(r['ratio_to_ar_1_extra']):>7s} {fmt(r['ratio_to_ddpg']):>7s}"
            f" {fmt(r['ratio_to_floor']):>7s} {fmt(r['ratio_to_sb3']):>7s}"
            f" {r['update_share']:7.0%} {r['seed_steps_per_s']:12.0f} {fmt(r['gain_over_single_seed']):>6s}"
            + (f" {fmt(r['ratio_to_eager']):>7s}" if compiled else "")
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
