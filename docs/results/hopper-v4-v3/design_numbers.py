"""The third edition's design tables (power, equivalence margin, budget), from the committed records.

    python docs/results/hopper-v4-v3/design_numbers.py            # prints the tables
    python docs/results/hopper-v4-v3/design_numbers.py --write    # rewrites them in DESIGN.md

Inputs, all in git: the second edition's report (``docs/results/hopper-v4/results.json``: each planned
pair's pooled SD per score), the main job at today's defaults (``docs/results/learning/main_job.json``:
the spread of today's policies, and each run's own s / 1k steps, evaluations included) and the quiet
benchmark at today's defaults (``benchmarks/results_hopper_cpu_families_sb3.json``, after the levers).
``tests/test_docs.py`` keeps DESIGN.md's tables this script's output.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path

import numpy as np

from torchrl_robust.evaluation.stats import _pooled_sd, detectable_difference, equivalence_margin, runs_needed

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
V2 = ROOT / "docs" / "results" / "hopper-v4" / "results.json"
MAIN_JOB = ROOT / "docs" / "results" / "learning" / "main_job.json"
BENCHMARK = ROOT / "benchmarks" / "results_hopper_cpu_families_sb3.json"

SEEDS = 8
FEW_SEEDS = 5  # the smallest plan the design weighs
FRAMES = 300_000
RANDOM_FRAMES = 25_000  # uniform-random frames: collection only, no update
PAIRS = [("EAR-DDPG", "AR-DDPG (1:1)"), ("EAR-TD3", "AR-TD3 (1:1)")]
SCORES = {"grid_mean": "grid mean", "worst_cell": "worst cell", "judge_attacked": "judge-attacked"}
# the primary family: both planned pairs on each of the three scores, Holm over all six (across scores)
FAMILY = len(PAIRS) * len(SCORES)
# the benchmark's cases of the study's settings; the baselines' seeds under the reduced plan
SETTINGS = [
    ("ddpg", "DDPG", 4),
    ("ar_10_extra", "AR-DDPG (10:1)", 4),
    ("ar_1_extra", "AR-DDPG (1:1)", SEEDS),
    ("ear", "EAR-DDPG", SEEDS),
    ("td3", "TD3", 4),
    ("ar_td3_1", "AR-TD3 (1:1)", SEEDS),
    ("ear_td3", "EAR-TD3", SEEDS),
]
# the main job's variants and the benchmark case each ran
MAIN_JOB_CASES = {"ear_ddpg": "ear", "ar_ddpg_1": "ar_1_extra"}
SESSION_TRAINING_H = 2.5  # a job must finish inside its session (the second edition's rule)


def _power_row(pair: str, score: str, sd: float, source: str) -> str:
    holm = 0.05 / FAMILY
    detectable = (
        f"{detectable_difference(sd, SEEDS):.0f} ({detectable_difference(sd, SEEDS, alpha=holm):.0f})"
    )
    runs = f"{runs_needed(sd, 200.0)} ({runs_needed(sd, 200.0, alpha=holm)})"
    margins = f"±{equivalence_margin(sd, SEEDS):.0f} | ±{equivalence_margin(sd, 2 * SEEDS):.0f}"
    return f"| {pair} | {score} | {sd:.0f} ({source}) | {detectable} | {runs} | {margins} |"


def power_table() -> list[str]:
    """The power table's rows: each planned pair's spread, detectable difference, runs and TOST margin."""
    comparisons = json.loads(V2.read_text())["comparisons"]
    sd = {(c["first"], c["second"], c["metric"]): c["pooled_sd"] for c in comparisons}
    rows = [
        "| pair | score | spread (pooled SD) | detectable at 8 vs 8, p ≤ 0.05 (Holm's strictest step) "
        "| runs a side for 200 (Holm) | TOST margin at 8 vs 8 | at 16 vs 16 |",
        "|---|---|---|---|---|---|---|",
    ]
    for first, second in PAIRS:
        for metric, label in SCORES.items():
            rows.append(
                _power_row(f"{first} − {second}", label, sd[(first, second, metric)], "second edition")
            )
    runs = json.loads(MAIN_JOB.read_text())["runs"]
    groups = [np.array([r["return"] for r in runs if r["variant"] == v]) for v in MAIN_JOB_CASES]
    s = float(_pooled_sd(*groups))
    n = "+".join(str(len(g)) for g in groups)
    rows.append(
        _power_row("EAR-DDPG − AR-DDPG (1:1)", "nominal return", s, f"main job, today's defaults, {n} runs")
    )
    return rows


def _benchmark() -> dict[str, float]:
    return {r["case"]: r["sec_per_1k_median"] for r in json.loads(BENCHMARK.read_text())["rows"]}


def in_run_factor(bench: dict[str, float]) -> tuple[float, list[float]]:
    """The main job's own s / 1k steps (evaluations included, beside another job) over the benchmark's."""
    runs = json.loads(MAIN_JOB.read_text())["runs"]
    factors = [r["sec_per_1k_steps"] / bench[MAIN_JOB_CASES[r["variant"]]] for r in runs]
    return statistics.median(factors), factors


def budget_table() -> list[str]:
    """The budget table's rows: hours per run and core-hours per plan, then the factor's note."""
    bench = _benchmark()
    factor, factors = in_run_factor(bench)
    learning_k = (FRAMES - RANDOM_FRAMES) / 1000
    rows = [
        f"| setting | benchmark s / 1k (quiet) | × in-run factor {factor:.2f} "
        f"| h per {FRAMES // 1000}k-frame run "
        f"| fits a {SESSION_TRAINING_H} h job | core-h, 8 seeds | core-h, reduced plan (seeds) "
        f"| core-h, {FEW_SEEDS} seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    full = reduced = few = 0.0
    for case, label, seeds in SETTINGS:
        per_1k = bench[case] * factor
        hours = per_1k * learning_k / 3600
        full += SEEDS * hours
        reduced += seeds * hours
        few += FEW_SEEDS * hours
        fits = "yes" if hours <= SESSION_TRAINING_H else "**no**"
        rows.append(
            f"| {label} | {bench[case]:.2f} | {per_1k:.1f} | {hours:.2f} | {fits} | {SEEDS * hours:.1f} "
            f"| {seeds * hours:.1f} ({seeds}) | {FEW_SEEDS * hours:.1f} |"
        )
    totals = " | ".join(f"**{h:.0f}** ({h / 2:.0f} h of two cores)" for h in (full, reduced, few))
    rows.append(f"| **total** | | | | | {totals} |")
    rows.append("")
    rows.append(
        f"In-run factor: the median of the main job's runs' own s / 1k steps over the benchmark's entry for "
        f"the same setting ({', '.join(f'{f:.2f}' for f in factors)}): evaluations every 20k frames, and "
        "another training job on the other core."
    )
    return rows


TABLES = {"power": power_table, "budget": budget_table}


def rendered() -> dict[str, str]:
    """Each table as the markdown DESIGN.md holds between its markers."""
    return {name: "\n".join(make()) for name, make in TABLES.items()}


def write(design: Path) -> None:
    """Rewrites each table between its markers in ``design``."""
    text = design.read_text()
    for name, table in rendered().items():
        pattern = re.compile(rf"(<!-- {name} table -->\n).*?(\n<!-- end of {name} table -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(
                f"{design} has no '<!-- {name} table -->' ... '<!-- end of {name} table -->' block"
            )
        text = pattern.sub(lambda m, table=table: m.group(1) + table + m.group(2), text)
    design.write_text(text)


def main() -> None:
    """Prints the tables, or writes them into DESIGN.md with ``--write``."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--write", action="store_true", help="rewrite the tables in DESIGN.md")
    args = parser.parse_args()
    if args.write:
        write(HERE / "DESIGN.md")
    else:
        for name, table in rendered().items():
            print(f"## {name}\n{table}\n")


if __name__ == "__main__":
    sys.exit(main())
