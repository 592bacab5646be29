"""The defaults pilot's table: return, gait, the critic's calibration and the attack's drop per variant.

    python docs/results/learning/pilot_table.py outputs/learning-pilot --record docs/results/learning/record \
        --out docs/results/learning/pilot.json

Reads ``<root>/<variant>/seed-<s>/result.json`` (written by the trainer's final evaluation: 10 nominal
episodes and 10 under the worst-vertex attack at the run's α, same env seeds), copies each finished
run's small files (config, result, metrics; no checkpoints) into ``--record``, and prints a Markdown
table. With ``--checkpoints`` the record is the studies' (:mod:`torchrl_robust.evaluation.record`): the
small files, the run's overrides and a slim final checkpoint (actor, critics, adversary: what a robustness
grid evaluates, ``checkpoint=<record>/<variant>``), so the runs can be evaluated again after their
session. With ``--marks`` the per-seed table reads the run's gait at every evaluation mark of its
``metrics.csv`` (h hops, s stands, f falls; five marks a group), since one evaluation of the final
checkpoint reads a gait the next marks may change. Across-seed intervals are 95% t intervals over the
runs (scipy).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
from pathlib import Path

import numpy as np
from scipy import stats

SMALL_FILES = ("config.yaml", "result.json", "metrics.csv")


def _ci(values: list[float]) -> str:
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if len(x) == 0:
        return "–"
    if len(x) == 1:
        return f"{x[0]:.3g}"
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))
    return f"{x.mean():.3g} [{x.mean() - half:.3g}, {x.mean() + half:.3g}]"


def _bounds(ci: list[float | None] | None) -> tuple[float, float]:
    """A run's paired interval, NaN where it has none (one episode gives no interval: bounds ``None``)."""
    lo, hi = ci or (None, None)
    return (float("nan") if lo is None else lo, float("nan") if hi is None else hi)


def _final_lengths(metrics: Path, step: int) -> float | None:
    for line in metrics.read_text().splitlines()[1:]:
        s, key, value = line.split(",")
        if int(s) == step and key == "eval/episode_length":
            return float(value)
    return None


def _gait(length: float, ret: float) -> str:
    """``hops`` / ``stands`` / ``falls`` of one evaluation: the studies' rule (:func:`gait_of`)."""
    from torchrl_robust.evaluation.analysis import gait_of

    return gait_of({"episode_length": length, "return_per_step": ret / max(length, 1.0)})


def gaits_by_mark(metrics: Path) -> str:
    """The run's gait at each evaluation mark, in order: ``h`` / ``s`` / ``f`` (the studies' rule).

    Groups of five marks are separated by a space (at the main job's 20k cadence a group is 100k frames).
    """
    lengths, returns = {}, {}
    for line in metrics.read_text().splitlines()[1:]:
        step, key, value = line.split(",")
        if key == "eval/episode_length":
            lengths[int(step)] = float(value)
        elif key == "eval/return":
            returns[int(step)] = float(value)
    letters = [_gait(lengths[m], returns[m])[0] for m in sorted(lengths.keys() & returns.keys())]
    return " ".join("".join(letters[i : i + 5]) for i in range(0, len(letters), 5))


def main() -> None:
    """Reads the pilot's runs, records their small files and prints the table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("root")
    parser.add_argument("--record", default=None)
    parser.add_argument(
        "--checkpoints", action="store_true", help="record slim final checkpoints too (the studies' record)"
    )
    parser.add_argument(
        "--marks", action="store_true", help="the per-seed table reads the gait at every evaluation mark"
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    root = Path(args.root)
    runs = []
    for result_path in sorted(root.glob("*/seed-*/result.json")):
        run = result_path.parent
        result = json.loads(result_path.read_text())
        if result.get("status") != "complete":
            continue
        length = _final_lengths(run / "metrics.csv", result["frames"])
        ret = result["final_eval_return"]
        runs.append({
            "variant": run.parent.name, "seed": result["seed"], "algo": result["algo"], "return": ret,
            "episode_length": length, "return_per_step": ret / length if length else None,
            "hops": bool(length) and _gait(length, ret) == "hops",
            "q_bias_ratio": result["final_q_bias_ratio"], "q_bias": result["final_q_bias"],
            "q_mean": result["final_q_mean"], "mc_return": result["final_mc_return"],
            "attack_drop": result["final_attack_drop"], "attack_drop_ci": result["final_attack_drop_ci"],
            "attack_search": result["attack_search"], "sec_per_1k_steps": result["sec_per_1k_steps"],
        })  # fmt: skip
        if args.marks:
            runs[-1]["gaits_by_mark"] = gaits_by_mark(run / "metrics.csv")
        if args.record and not args.checkpoints:
            dest = Path(args.record) / run.parent.name / run.name
            dest.mkdir(parents=True, exist_ok=True)
            for name in SMALL_FILES:
                if (run / name).exists():
                    shutil.copy2(run / name, dest / name)
    if args.record and args.checkpoints:
        from torchrl_robust.evaluation.record import record_sweep

        for variant in sorted({root / r["variant"] for r in runs}):  # each seed-<s>/ is one run.py job
            record_sweep(variant, Path(args.record) / variant.name, training=True)
    variants = sorted({r["variant"] for r in runs})
    lines = [
        "| variant | runs | nominal return | hopping seeds | q_bias ratio (median; mean [CI]) | "
        "attack drop at α = 0.1 (mean over seeds [CI]) | runs whose own paired CI excludes 0 |",
        "|---|---|---|---|---|---|---|",
    ]
    table = {}
    for v in variants:
        rs = [r for r in runs if r["variant"] == v]
        ratios = [r["q_bias_ratio"] for r in rs]
        drops = [r["attack_drop"] for r in rs]
        positive = sum(1 for r in rs if _bounds(r["attack_drop_ci"])[0] > 0)
        table[v] = {
            "runs": len(rs),
            "median_q_bias_ratio": statistics.median(ratios),
            "hopping": sum(r["hops"] for r in rs),
        }
        lines.append(
            f"| {v} | {len(rs)} | {_ci([r['return'] for r in rs])} | {table[v]['hopping']} of {len(rs)} | "
            f"{statistics.median(ratios):.2f}; {_ci(ratios)} | {_ci(drops)} | {positive} of {len(rs)} |"
        )
    header = "| variant | seed | return | length | per step | q (mean) | realised | ratio | attack drop [CI] "
    lines += [
        "",
        header + ("| gait at each evaluation mark |" if args.marks else "|"),
        "|---|---|---|---|---|---|---|---|---|" + ("---|" if args.marks else ""),
    ]
    for r in runs:
        ci = _bounds(r["attack_drop_ci"])
        lines.append(
            f"| {r['variant']} | {r['seed']} | {r['return']:.0f} | {r['episode_length']:.0f} | "
            f"{r['return_per_step']:.2f} | {r['q_mean']:.3g} | {r['mc_return']:.3g} | "
            f"{r['q_bias_ratio']:.2f} | "
            f"{r['attack_drop']:.0f} [{ci[0]:.0f}, {ci[1]:.0f}] |"
            + (f" {r['gaits_by_mark']} |" if args.marks else "")
        )
    print("\n".join(lines))
    if args.out:
        Path(args.out).write_text(json.dumps({"runs": runs, "table": table, "markdown": lines}, indent=2))


if __name__ == "__main__":
    main()
