"""Which setting makes the earlier defaults' policies stand? DDPG from them to the field's, one change a rung.

    # one job per rung x seed, one process and one torch thread each; a job writes
    # <out>/<rung>-seed<s>.json when it finishes (finished jobs are skipped, so a folder grows)
    python benchmarks/learning_ladder.py train --rungs reward_scale plain_critic --seeds 0 1 \
        --frames 200000 --jobs 2 --out /tmp/learning-ladder
    # the table per rung (return at the last mark, runs that hop, median Q/MC) and the JSON
    python benchmarks/learning_ladder.py report benchmarks/learning_ladder/runs \
        --out benchmarks/learning_ladder

The learner is the project's ``algo=ddpg`` (the main job's learner, α = 0, so the rungs measure
learning, not robustness) on Hopper-v4, trained by ``run.py``'s ``train``. Rung 0 is ``run.py``'s
defaults until 2026-12-21 (``+preset=defaults_v2``, under which the recorded studies trained); each
later rung changes one more group of settings towards the field's (``reference_parity.SETTINGS``:
CleanRL's / the TD3 paper's), so the last rung is ``run.py``'s defaults since, and the project side of
``reference_parity.py``'s DDPG (but for the buffer, 5e5 here and 1e6 there: no run of 500k frames or
fewer fills either). Rungs are cumulative: the difference between neighbours is one change.
The network size is the first change (it was the last until the 23rd session): the issue asks for the
defaults at the main job's own size, and at 256-256 the middle rungs cost about 0.7 of a 400-300 run
(defaults_v2 took 120 min for 200k frames, the 256-256 last rung 87, side by side on the 2-core VM), so
each fits a 2.5 h job there; the 23rd session's VM ran DDPG 1.8x slower (20-24 s / 1k learning frames
against the benchmark's 11.3), where only the 256-256 rungs come near that. The last rung is the same
run in either order: its JSON (``random_frames-seed0.json``) was recorded under the old order's name
``size_256``, and says so.

The evaluation is the trainer's own: 10 deterministic episodes every 10k frames on fixed env
seeds, with the first critic's calibration (Q/MC) on the same episodes; a run hops when its
mean episode lasts over 500 steps at over 2 reward a step (the studies' rule).

The issue's other rung, the exploration noise on the executed mix (the default) or on the protagonist's
action before mixing, changes nothing at α = 0 (the mix is the protagonist's action), so it is not a rung
of this DDPG ladder: it is the main job's EAR-DDPG at α = 0.1 with that one change
(``JOB=noise bash docs/results/learning/main_job.sh train ear_ddpg_protagonist <seed>``), read against
the main job's own EAR-DDPG runs at the same budget and evaluation.

This is a benchmark, not a test: it trains for hours, prints numbers and writes JSON / Markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")

import numpy as np
import torch
from job_pool import die_with_parent
from reference_parity import (
    ENV,
    SETTINGS,
    _ci,
    _machine,
    _project_curve,
    gait,
    require_complete,
)

# (name, what this rung changes, the overrides it adds to the rung before it)
RUNGS: list[tuple[str, str, list[str]]] = [
    ("defaults_v2", "run.py's defaults until 2026-12-21 (+preset=defaults_v2): 400-300, LayerNorm + SiLU "
                    "critic, reward ×0.01, lr 1e-4 / 5e-4, batch 128, 10k random frames",
     ["+preset=defaults_v2"]),
    ("size_256", "256-256 actor and critic (the main job's size; the rest as above)",
     ["network.actor_cells=[256,256]", "network.critic_cells=[256,256]"]),
    ("reward_scale", "unscaled rewards", ["env.reward_scale=1.0"]),
    ("plain_critic", "plain ReLU critic (no LayerNorm)",
     ["network.critic_activation=relu", "network.critic_layer_norm=false"]),
    ("lr_batch", f"Adam {SETTINGS['lr']:g} for both, batch {SETTINGS['batch_size']}",
     [f"optim.actor_lr={SETTINGS['lr']}", f"optim.critic_lr={SETTINGS['lr']}",
      f"optim.batch_size={SETTINGS['batch_size']}"]),
    ("random_frames", f"{SETTINGS['random_frames'] // 1000}k uniform-random frames: the field's settings, "
                      "run.py's defaults since 2026-12-21",
     [f"train.init_random_frames={SETTINGS['random_frames']}"]),
]  # fmt: skip
RUNG_NAMES = [name for name, _, _ in RUNGS]


def rung_overrides(rung: str, seed: int, frames: int) -> list[str]:
    """``run.py`` overrides of ``rung``: the common ones, then every rung's changes up to it."""
    if rung not in RUNG_NAMES:
        raise SystemExit(f"unknown rung {rung!r}: one of {', '.join(RUNG_NAMES)}.")
    overrides = [
        "algo=ddpg", f"seed={seed}", f"env={ENV}", "logger=csv", "threads=1",
        f"train.total_frames={frames}", f"train.eval_every={SETTINGS['eval_every']}",
        f"train.eval_episodes={SETTINGS['eval_episodes']}", "train.eval_adversary=false",
    ]  # fmt: skip
    for _, _, changes in RUNGS[: RUNG_NAMES.index(rung) + 1]:
        overrides += changes
    return overrides


def _job(rung: str, seeds: tuple[int, ...], frames: int, out: str) -> str:
    """One run, or with several seeds one seed-stacked job (``seeds=[...]``, the trainer's vmap)."""
    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers import train, train_seeds
    from torchrl_robust.trainers.seed_stack import seed_run_dir

    torch.set_num_threads(1)
    paths = {s: Path(out) / f"{rung}-seed{s}.json" for s in seeds}
    if all(p.exists() for p in paths.values()):
        return f"{rung} seeds {list(seeds)}: exist, skipped"
    overrides = rung_overrides(rung, seeds[0], frames)
    started = time.time()
    if len(seeds) == 1:
        run_dirs = {seeds[0]: Path(out) / "runs" / f"{rung}-seed{seeds[0]}"}
        results = {seeds[0]: train(compose_config(overrides), run_dirs[seeds[0]])}
    else:
        job_dir = Path(out) / "runs" / f"{rung}-seeds{'-'.join(map(str, seeds))}"
        overrides.append(f"seeds=[{','.join(map(str, seeds))}]")
        results = dict(zip(seeds, train_seeds(compose_config(overrides), job_dir), strict=True))
        run_dirs = {s: seed_run_dir(job_dir, s) for s in seeds}
    wall = time.time() - started
    for s in seeds:
        require_complete(results[s], run_dirs[s])
    lines = []
    for s in seeds:
        payload = {
            "rung": rung, "seed": s, "seeds_in_job": list(seeds), "frames": frames, "env": ENV,
            "overrides": overrides, "started_at": started, "finished_at": time.time(), "wall_s": wall,
            "update_s": results[s]["update_time_s"], "machine": _machine(),
            # a resumed job's wall_s is its last attempt's only; the frame it resumed from says so
            "resumed_from": (results[s]["resumed"] or {}).get("frame"),
            "curve": _project_curve(run_dirs[s] / "metrics.csv"),
        }  # fmt: skip
        tmp = paths[s].with_suffix(".tmp")
        tmp.write_text(json.dumps(payload, indent=1))
        tmp.replace(paths[s])  # a job's file exists only once it is whole
        lines.append(
            f"{paths[s]}: {payload['curve'][-1]['return']:.0f} at {frames} frames, {wall / 60:.1f} min"
        )
    return "\n".join(lines)


def cmd_train(args) -> None:
    Path(args.out).mkdir(parents=True, exist_ok=True)
    groups = [tuple(args.seeds)] if args.stack else [(s,) for s in args.seeds]
    jobs = [(r, g) for r in args.rungs for g in groups]  # a rung's seeds side by side, rung after rung
    with ProcessPoolExecutor(args.jobs, initializer=die_with_parent) as pool:
        for f in [pool.submit(_job, r, g, args.frames, args.out) for r, g in jobs]:
            print(f.result(), flush=True)


def summarise(runs: list[dict]) -> list[dict]:
    """Per rung, at the largest frame count every run of the rung reached."""
    rows = []
    for name, change, _ in RUNGS:
        rs = sorted((r for r in runs if r["rung"] == name), key=lambda r: r["seed"])
        if not rs:
            continue
        mark = min(r["curve"][-1]["frames"] for r in rs)
        last = [next(c for c in r["curve"] if c["frames"] == mark) for r in rs]
        mean, lo, hi = _ci(np.array([c["return"] for c in last]))
        q = [c["q_bias_ratio"] for c in last if c.get("q_bias_ratio") is not None]
        # one evaluation is noisy (a standing policy can fall once): the last five marks up to `mark` too
        tails = [[c for c in r["curve"] if c["frames"] <= mark][-5:] for r in rs]
        rows.append({
            "rung": name, "change": change, "frames": mark, "seeds": [r["seed"] for r in rs],
            "returns": [c["return"] for c in last], "mean": mean, "ci": [lo, hi],
            "gaits": [gait(c) for c in last], "hops": sum(gait(c) == "hops" for c in last),
            "q_bias_ratios": q, "q_bias_ratio_median": float(np.median(q)) if q else float("nan"),
            "wall_min": [r["wall_s"] / 60 for r in rs],
            "resumed_from": [r.get("resumed_from") for r in rs],
            "last5_mean": [float(np.mean([c["return"] for c in t])) for t in tails],
            "last5_gaits": [[gait(c) for c in t] for t in tails],
            "q_bias_ratio_last5_median": [float(np.median([c["q_bias_ratio"] for c in t])) for t in tails],
        })  # fmt: skip
    return rows


def markdown(rows: list[dict], command: str) -> str:
    lines = [
        "Hopper-v4, the project's DDPG (α = 0), from `run.py`'s defaults towards the field's settings, one "
        "change a rung, each rung keeping the ones above (`benchmarks/learning_ladder.py`). Deterministic "
        "return of 10 episodes per run at the rung's last common mark: mean [95% t interval] and per seed; "
        "gait per seed (hops: episodes over 500 steps at over 2 a step); median Q/MC of the first critic. "
        "The last column reads the five evaluations up to that mark (h hops, s stands, f falls), since one "
        "evaluation of a standing policy can catch it falling.",
        "",
        "| rung | change | frames | return | per seed | gaits | Q/MC "
        "| last 5 marks per seed: mean return, gaits, median Q/MC |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lo, hi = r["ci"]
        band = f" [{lo:,.0f}, {hi:,.0f}]" if np.isfinite(lo) else ""
        n = len(r["seeds"])
        cells = [
            r["rung"], r["change"], f"{r['frames'] // 1000}k", f"{r['mean']:,.0f}{band} (n = {n})",
            ", ".join(f"{v:,.0f}" for v in r["returns"]), f"{r['hops']} of {n} hop ({', '.join(r['gaits'])})",
            f"{r['q_bias_ratio_median']:.2f}",
            "; ".join(
                f"{m:,.0f}, {'/'.join(g[0] for g in gaits)}, {q:.1f}"
                for m, gaits, q in zip(r["last5_mean"], r["last5_gaits"], r["q_bias_ratio_last5_median"])
            ),
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")

    def _wall(minutes: float, resumed_from: int | None) -> str:
        return f"{minutes:.0f}" if resumed_from is None else f"{minutes:.0f} (from {resumed_from // 1000}k)"

    def _walls(row: dict) -> str:
        resumed = row.get("resumed_from") or [None] * len(row["seeds"])  # reports made before it was kept
        return ", ".join(map(_wall, row["wall_min"], resumed))

    walls = "; ".join(f"{r['rung']} {_walls(r)}" for r in rows)
    missing = [name for name in RUNG_NAMES if name not in {r["rung"] for r in rows}]
    if missing:  # a neighbour's difference is one change only when every rung between is there
        lines += ["", f"Not trained yet: {', '.join(f'`{m}`' for m in missing)} (each row above keeps every "
                  "change of the rungs before it, trained or not)."]  # fmt: skip
    lines += [
        "",
        "Wall time per job, minutes (one torch thread, two jobs side by side on 2 cores; a seed-stacked "
        "job's time is shared by its seeds; 'from 50k': the last attempt only, of a job resumed from its "
        f"checkpoint at 50k frames): {walls}.",
        "", "Command:", "", "```bash", command, "```", "",
    ]  # fmt: skip
    return "\n".join(lines)


def cmd_report(args) -> None:
    runs = [json.loads(p.read_text()) for p in sorted(Path(args.folder).glob("*-seed*.json"))]
    if not runs:
        raise SystemExit(f"no finished jobs (<rung>-seed<s>.json) in {args.folder}: run `train` first.")
    rows = summarise(runs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/learning_ladder.py " + " ".join(args.command_line)
    (out / "results.md").write_text(markdown(rows, command))
    (out / "results.json").write_text(json.dumps({"rungs": rows}, indent=1))
    print(markdown(rows, command))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train jobs, one JSON each")
    t.add_argument("--rungs", nargs="+", choices=RUNG_NAMES, default=RUNG_NAMES)
    t.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    t.add_argument("--frames", type=int, default=200_000)
    t.add_argument("--stack", action="store_true", help="train the seeds of a rung in one seed-stacked job")
    t.add_argument("--jobs", type=int, default=2, help="processes side by side (one torch thread each)")
    t.add_argument("--out", required=True, help="folder for the jobs' JSON (outside the checkout)")
    r = sub.add_parser("report", help="the table and JSON from a folder of finished jobs")
    r.add_argument("folder")
    r.add_argument("--out", default="benchmarks/learning_ladder")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    args.command_line = argv
    cmd_train(args) if args.cmd == "train" else cmd_report(args)


if __name__ == "__main__":
    main()
