"""A study report from a training sweep and its evaluation sweeps: tables, paired statistics, plots.

``python -m torchrl_robust.evaluation.report --train <sweep> --grid <sweep> [--actions <sweep>] --out <dir>``
writes ``results.md`` (generated tables only: a hand-written report next to it quotes
them), ``results.json``, the three sweeps' ``summary_*.csv`` and ``heatmaps.png``,
``mass_curves.png``, ``learning_curves.png``.

Two kinds of comparison, because they answer different questions:

- **across training seeds** (the question "is algorithm A more robust than B?"): a
  score per run (e.g. the mean return over the whole mass × friction grid), then the
  difference of the algorithms' mean scores, with a percentile-bootstrap 95% interval
  (resampling each algorithm's runs) for its spread and an exact permutation test for
  the verdict. With 3 runs per algorithm the bootstrap interval under-covers, and no
  permutation p-value can fall below 0.1: such a comparison is *not significant* by
  construction, and the report says so.
- **paired over test conditions** (given these trained runs, where does A beat B?):
  per (cell, episode seed), the return averaged over each algorithm's runs; the
  conditions are shared (same episode seeds everywhere), so TorchRL's
  :func:`~torchrl.collectors.paired_comparison` applies. Where some run's record has
  only cell means (:mod:`torchrl_robust.evaluation.record`), the conditions are cells.
  Its interval leaves out training-seed variance and must not be read as the answer to
  the first question.

The inputs can be live sweep folders or a study's record in git (the same layout).
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import statistics
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torchrl.collectors import paired_comparison

from torchrl_robust.evaluation.stats import mean_ci
from torchrl_robust.evaluation.summary import _job_dirs, algo_label, ordered_labels, write_summary

__all__ = [
    "MIN_PAIRED_CONDITIONS",
    "SCORES",
    "compare_across_seeds",
    "compare_paired",
    "load_episodes",
    "load_training",
    "main",
    "nominal_gait",
    "run_scores",
    "write_report",
]


# fewer shared conditions than this: compare_paired gives the difference and interval, no verdict
MIN_PAIRED_CONDITIONS = 10

# per-run robustness scores
SCORES = {
    "nominal": "return at mass × 1, friction × 1 (the action-perturbation sweep's `none`)",
    "grid_mean": "mean return over all mass × friction cells",
    "worst_cell": "lowest cell mean over the mass × friction grid",
    "mass_mean": "mean return over the masses at friction × 1",
    "attacked": "return under the vertex attack at the run's training α, nominal dynamics",
}


def _cell_mean(row: dict) -> float:
    """Mean return over a run × cell row's episodes (its ``return_mean`` where the episodes are not kept)."""
    if row.get("returns") is None:
        return float(row["return_mean"])
    return sum(row["returns"]) / len(row["returns"])


def _label(run: dict) -> str:
    return algo_label(run["algo"], run.get("update_ratio"), run.get("schedule"))


def load_training(train_dir: str | Path) -> list[dict[str, Any]]:
    """One dict per finished training job of the sweep: its ``result.json`` plus label and folder."""
    runs = []
    for job in _job_dirs(Path(train_dir)):
        path = job / "result.json"
        if path.exists():
            result = json.loads(path.read_text())
            runs.append({**result, "label": _label(result), "run_dir": str(job)})
    return runs


def load_episodes(eval_dir: str | Path) -> list[dict[str, Any]]:
    """One dict per run × cell of an evaluation sweep, with the per-episode returns."""
    rows = []
    for job in _job_dirs(Path(eval_dir)):
        path = job / "grid.json"
        if not path.exists():
            continue
        payload = json.loads(path.read_text())
        for run in payload["runs"]:
            info = run["run"]
            for cell in run["rows"]:
                # the episode seeds are the pairing key across runs
                rows.append({**info, **cell, "label": _label(info), "seeds": run.get("episode_seeds")})
    return rows


def run_scores(
    episodes: Sequence[dict], actions: Sequence[dict] = ()
) -> dict[tuple[str, int], dict[str, float]]:
    """``(label, training seed)`` → the :data:`SCORES` of that run (NaN where a sweep lacks the cell).

    Args:
        episodes: rows of the mass × friction sweep (:func:`load_episodes`).
        actions: rows of the action-perturbation sweep, for ``nominal`` and ``attacked``.
    """
    nan = float("nan")
    cells: dict[tuple[str, int], dict[tuple[float, float], float]] = defaultdict(dict)
    for r in episodes:
        if r["kind"] == "none":
            cells[(r["label"], r["seed"])][(r["mass"], r["friction"])] = _cell_mean(r)
    nominal, attacked = {}, {}
    for r in actions:
        if (r["mass"], r["friction"]) != (1.0, 1.0):
            continue
        if r["kind"] == "none":
            nominal[(r["label"], r["seed"])] = _cell_mean(r)
        elif r["kind"] == "vertex" and r["level"] == r["alpha"]:
            attacked[(r["label"], r["seed"])] = _cell_mean(r)
    scores = {}
    for key in sorted(set(cells) | set(nominal)):
        grid = cells.get(key, {})
        at_nominal_friction = [v for (m, f), v in grid.items() if f == 1.0]
        scores[key] = {
            "nominal": nominal.get(key, grid.get((1.0, 1.0), nan)),
            "grid_mean": sum(grid.values()) / len(grid) if grid else nan,
            "worst_cell": min(grid.values()) if grid else nan,
            "mass_mean": sum(at_nominal_friction) / len(at_nominal_friction) if at_nominal_friction else nan,
            "attacked": attacked.get(key, nan),
        }
    return scores


def compare_across_seeds(
    first: Sequence[float], second: Sequence[float], *, num_resamples: int = 10_000, seed: int = 0
) -> dict[str, Any]:
    """Difference of mean scores across runs: a bootstrap 95% interval and an exact permutation test.

    The interval (percentile bootstrap, each side's runs resampled independently) describes the
    spread; the verdict comes from the two-sided exact permutation p-value of the difference of
    means (every split of the pooled runs into the two group sizes), significant at p ≤ 0.05.
    With few runs no split can reach that: 3 vs 3 runs cannot go below p = 0.1, and the
    verdict then says so (``min_p``). One run on a side gives no verdict (``None``).

    Examples:
        >>> out = compare_across_seeds([10.0, 11.0, 12.0, 13.0], [1.0, 2.0, 3.0, 4.0])
        >>> out["difference"], round(out["p_permutation"], 3), out["significant"]
        (9.0, 0.029, True)
        >>> out = compare_across_seeds([10.0, 11.0, 12.0], [1.0, 2.0, 3.0])
        >>> round(out["p_permutation"], 2), out["significant"]  # the best 3 vs 3 can do
        (0.1, False)
        >>> compare_across_seeds([1.0], [2.0, 3.0])["significant"] is None
        True
    """
    a, b = torch.tensor(list(first), dtype=torch.float64), torch.tensor(list(second), dtype=torch.float64)
    g = torch.Generator().manual_seed(seed)
    resampled_a = a[torch.randint(len(a), (num_resamples, len(a)), generator=g)].mean(-1)
    resampled_b = b[torch.randint(len(b), (num_resamples, len(b)), generator=g)].mean(-1)
    quantiles = torch.tensor([0.025, 0.975], dtype=torch.float64)
    low, high = (resampled_a - resampled_b).quantile(quantiles).tolist()
    pooled, n, m = [*map(float, first), *map(float, second)], len(a), len(b)
    total, observed = sum(pooled), abs(float(a.mean() - b.mean()))
    # every split of the pooled runs into groups of the two sizes, by the first group's sum
    diffs = [abs(s / n - (total - s) / m) for s in map(sum, itertools.combinations(pooled, n))]
    p_value = sum(d >= observed - 1e-9 for d in diffs) / len(diffs)
    # the observed split always counts; with equal sizes its mirror image (groups swapped) too
    min_p = (2 if n == m else 1) / len(diffs)
    return {
        "difference": float(a.mean() - b.mean()),
        "ci_low": low,
        "ci_high": high,
        "p_permutation": p_value,
        "min_p": min_p,
        "n_first": len(a),
        "n_second": len(b),
        "significant": (p_value <= 0.05) if min(len(a), len(b)) >= 2 else None,
    }


def compare_paired(
    episodes: Sequence[dict], first: str, second: str, *, kind: str = "none", num_resamples: int = 10_000
) -> dict[str, Any] | None:
    """TorchRL's ``paired_comparison`` over the test conditions of ``kind`` cells both algorithms share.

    A condition is a (cell, episode seed) pair when every row involved keeps its episodes'
    returns, else a cell (a record rebuilt from cell means has no episodes; mixing the two
    units would weight runs unevenly). Each algorithm's return in a condition is the mean
    over its training runs; only the conditions both algorithms were evaluated on are used.
    Under :data:`MIN_PAIRED_CONDITIONS` shared conditions there is no verdict
    (``significant`` is ``None``).
    """
    rows = [r for r in episodes if r["label"] in (first, second) and r["kind"] == kind]
    by_episode = all(r.get("returns") is not None for r in rows)
    per: dict[str, dict[tuple, list[float]]] = {first: defaultdict(list), second: defaultdict(list)}
    for r in rows:
        cell = (r["mass"], r["friction"], r["level"])
        if by_episode:
            for s, ret in zip(r["seeds"], r["returns"], strict=True):
                per[r["label"]][(*cell, s)].append(ret)
        else:
            per[r["label"]][cell].append(_cell_mean(r))
    shared = sorted(set(per[first]) & set(per[second]))
    if not shared:
        return None
    a = torch.tensor([sum(per[first][c]) / len(per[first][c]) for c in shared], dtype=torch.float64)
    b = torch.tensor([sum(per[second][c]) / len(per[second][c]) for c in shared], dtype=torch.float64)
    out = paired_comparison(
        a, b, statistic="mean", num_resamples=num_resamples, generator=torch.Generator().manual_seed(0)
    )
    low, high = float(out["ci_low"]), float(out["ci_high"])
    return {
        "difference": float(out["estimate"]),
        "ci_low": low,
        "ci_high": high,
        "probability_of_improvement": float(out["probability_of_improvement"]),
        "conditions": len(shared),
        "unit": "cell × episode seed" if by_episode else "cell",
        # a bootstrap over a handful of conditions gives an interval, not evidence
        "significant": None if len(shared) < MIN_PAIRED_CONDITIONS else not low <= 0.0 <= high,
    }


def _run_means(rows: Sequence[dict], label: str, **match) -> list[float]:
    """Each run's mean episode return in the rows of ``label`` whose fields equal ``match``."""
    return [_cell_mean(r) for r in rows if r["label"] == label and all(r[k] == v for k, v in match.items())]


def _fmt_ci(stats: dict) -> str:
    if stats["n"] < 2:
        return f"{stats['mean']:.0f} (1 run)"
    return f"{stats['mean']:.0f} [{stats['ci_low']:.0f}, {stats['ci_high']:.0f}]"


def _verdict(c: dict) -> str:
    if c["significant"] is None:
        return f"no verdict ({c['conditions']} conditions)" if "conditions" in c else "no verdict (1 run)"
    if c["significant"]:
        return "**significant**"
    if c.get("min_p", 0.0) > 0.05:
        return f"not significant (p ≥ {c['min_p']:.2f} at {c['n_first']} vs {c['n_second']} runs)"
    return "not significant"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _timing_section(training: list[dict], reference: str) -> tuple[str, dict]:
    by_label = defaultdict(list)
    for r in training:
        by_label[r["label"]].append(r)
    # statistics.median averages the two middle values (torch's median takes the lower one)
    med = {lb: statistics.median(r["sec_per_1k_steps"] for r in rs) for lb, rs in by_label.items()}
    rows, data = [], {}
    for lb in ordered_labels(by_label):
        per_1k = sorted(r["sec_per_1k_steps"] for r in by_label[lb])
        # a record rebuilt from a published table may not know a run's training time
        known = [r["train_time_s"] for r in by_label[lb] if r.get("train_time_s") is not None]
        hours = sum(known) / 3600
        data[lb] = {"sec_per_1k_median": med[lb], "runs": len(per_1k), "train_hours": hours,
                    "train_hours_runs": len(known)}  # fmt: skip
        hours_md = "–" if not known else f"{hours:.2f}"
        if known and len(known) < len(per_1k):
            hours_md += f" ({len(known)} of {len(per_1k)} runs)"
        rows.append(
            [
                lb,
                str(len(per_1k)),
                f"{med[lb]:.2f} ({per_1k[0]:.2f}–{per_1k[-1]:.2f})",
                f"{med[lb] / med[reference]:.2f}" if reference in med else "–",
                f"{med[lb] / med['DDPG']:.2f}" if "DDPG" in med else "–",
                hours_md,
            ]
        )
    header = ["", "runs", "s / 1k steps, median (range)", f"/ {reference}", "/ DDPG", "CPU-hours in all"]
    return _table(header, rows), data


def nominal_gait(actions: Sequence[dict]) -> dict[tuple[str, int], dict[str, float]]:
    """``(label, seed)`` → mean episode length and return per step at nominal dynamics, no perturbation.

    Tells a policy that stands still (full-length episodes at about the alive bonus per
    step, ≈ 1 on Hopper) from one that hops and falls. Runs whose record kept no episode
    lengths are left out.
    """
    out = {}
    for r in actions:
        if r["kind"] == "none" and (r["mass"], r["friction"]) == (1.0, 1.0) and r.get("lengths"):
            lengths = r["lengths"]
            out[(r["label"], r["seed"])] = {
                "episode_length": sum(lengths) / len(lengths),
                "return_per_step": sum(r["returns"]) / sum(lengths),
            }
    return out


def _runs_table(training: list[dict], gait: dict[tuple[str, int], dict[str, float]]) -> str:
    episodes = "/".join(sorted({str(r["eval_episodes"]) for r in training}))
    rows = []
    for lb in ordered_labels({r["label"] for r in training}):
        for r in sorted((r for r in training if r["label"] == lb), key=lambda r: r["seed"]):
            attacked = r.get("final_eval_return_vertex_adversary")
            g = gait.get((r["label"], r["seed"]))
            rows.append(
                [
                    r["label"],
                    str(r["seed"]),
                    f"{r['frames']:,}",
                    f"{r['sec_per_1k_steps']:.2f}",
                    f"{r['final_eval_return']:.0f}",
                    "–" if attacked is None else f"{attacked:.0f}",
                    "–" if g is None else f"{g['episode_length']:.0f}",
                    "–" if g is None else f"{g['return_per_step']:.2f}",
                ]
            )
    header = [
        "",
        "seed",
        "frames",
        "s / 1k steps",
        f"final eval return ({episodes} episodes)",
        "under vertex attack",
        "nominal episode length",
        "return / step",
    ]
    return _table(header, rows)


def _per_algorithm(scores: dict, labels: list[str], metrics: list[str]) -> dict[str, dict[str, dict]]:
    return {
        lb: {m: mean_ci([s[m] for (label, _), s in sorted(scores.items()) if label == lb]) for m in metrics}
        for lb in labels
    }


def _mass_table(episodes: list[dict], labels: list[str]) -> str | None:
    masses = sorted({r["mass"] for r in episodes if r["kind"] == "none" and r["friction"] == 1.0})
    if not masses:
        return None
    rows = []
    for lb in labels:
        means = [_run_means(episodes, lb, kind="none", mass=m, friction=1.0) for m in masses]
        rows.append([lb, *(f"{sum(v) / len(v):.0f}" if v else "–" for v in means)])
    return _table(["", *(f"{m:g}" for m in masses)], rows)


def _action_stats(actions: list[dict]) -> dict[str, dict[str, dict]]:
    conditions = sorted({(r["kind"], r["level"]) for r in actions}, key=lambda c: (c[0] != "none", c))
    stats: dict[str, dict[str, dict]] = defaultdict(dict)
    for lb in ordered_labels({r["label"] for r in actions}):
        for kind, level in conditions:
            name = f"{kind}:{level:g}" if kind != "none" else "none"
            stats[lb][name] = mean_ci(_run_means(actions, lb, kind=kind, level=level))
    return stats


def _across_seeds(scores: dict, labels: list[str], metrics: list[str], subject: str) -> list[dict]:
    def per_run(label: str, metric: str) -> list[float]:
        return [s[metric] for (lb, _), s in sorted(scores.items()) if lb == label]

    if subject not in labels:
        return []
    return [
        {
            "first": subject,
            "second": other,
            "metric": m,
            **compare_across_seeds(per_run(subject, m), per_run(other, m)),
        }
        for other in labels
        if other != subject
        for m in metrics
    ]


def _paired(episodes: list[dict], actions: list[dict], labels: list[str], subject: str) -> list[dict]:
    out = []
    for other in [lb for lb in labels if lb != subject]:
        for name, source, kind in (
            ("mass × friction grid", episodes, "none"),
            ("vertex attacks", actions, "vertex"),
        ):
            c = compare_paired(source, subject, other, kind=kind) if source else None
            if c is not None:
                out.append({"first": subject, "second": other, "conditions_of": name, **c})
    return out


def _interval(c: dict) -> str:
    return f"[{c['ci_low']:+.0f}, {c['ci_high']:+.0f}]"


def _plots(out: Path, training: list[dict]) -> list[Path]:
    from torchrl_robust.evaluation.plots import (
        plot_heatmaps,
        plot_learning_curves,
        plot_mass_curves,
        read_summary,
    )

    grid_rows = read_summary(out / "summary_mass_friction.csv")
    runs_by_label = defaultdict(list)
    for r in training:
        runs_by_label[r["label"]].append(Path(r["run_dir"]))
    plots = [
        plot_heatmaps(grid_rows, out),
        plot_mass_curves(grid_rows, out),
        plot_learning_curves({lb: runs_by_label[lb] for lb in ordered_labels(runs_by_label)}, out),
    ]
    return [p for p in plots if p is not None]


def write_report(
    train_dir: str | Path,
    grid_dir: str | Path,
    out_dir: str | Path,
    *,
    actions_dir: str | Path | None = None,
    subject: str = "EAR-DDPG",
    reference: str = "AR-DDPG (1:1)",
) -> dict[str, Any]:
    """Writes ``results.md``, ``results.json``, the summaries and plots to ``out_dir``; returns the JSON."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sweeps = {"training": train_dir, "mass_friction": grid_dir, "action_perturbation": actions_dir}
    for name, sweep in sweeps.items():
        if sweep is not None:
            write_summary(sweep, plots=False)
            shutil.copyfile(Path(sweep) / "summary.csv", out / f"summary_{name}.csv")

    training = load_training(train_dir)
    episodes = load_episodes(grid_dir)
    actions = load_episodes(actions_dir) if actions_dir is not None else []
    scores = run_scores(episodes, actions)
    labels = ordered_labels({lb for lb, _ in scores})
    # the scores some run has (a sweep left out leaves its scores NaN everywhere)
    metrics = [m for m in SCORES if any(s[m] == s[m] for s in scores.values())]
    per_algo = _per_algorithm(scores, labels, metrics)
    action_stats = _action_stats(actions) if actions else {}
    comparisons = _across_seeds(scores, labels, metrics, subject)
    paired = _paired(episodes, actions, labels, subject)
    timing_md, timing = _timing_section(training, reference)

    md = ["<!-- generated by python -m torchrl_robust.evaluation.report; do not edit by hand -->\n"]
    md += ["## Training cost (Table-1 style, from the study's own runs)\n", timing_md, ""]
    gait = nominal_gait(actions)
    md += ["## Runs\n", _runs_table(training, gait), ""]
    md += [
        "Episode length and return per step: the action-perturbation sweep's unperturbed episodes, "
        "where the record kept them. About 1,000 steps at ≈ 1 per step is a policy that stands "
        "still (Hopper's alive bonus is 1 per step).\n"
    ]
    md += ["## Robustness scores per algorithm (mean over runs [95% t-interval over runs])\n"]
    rows = [
        [lb, str(per_algo[lb][metrics[0]]["n"]), *(_fmt_ci(per_algo[lb][m]) for m in metrics)]
        for lb in labels
    ]
    md += [_table(["", "runs", *metrics], rows), "", "; ".join(f"`{m}`: {SCORES[m]}" for m in metrics) + "."]
    if (mass_md := _mass_table(episodes, labels)) is not None:
        md += ["", "## Return against body mass at friction × 1 (mean over runs)\n", mass_md]
    if action_stats:
        names = list(next(iter(action_stats.values())))
        rows = [[lb, *(_fmt_ci(s[n]) for n in names)] for lb, s in action_stats.items()]
        md += [
            "",
            "## Action perturbations at nominal dynamics (mean over runs [95% t-interval over runs])\n",
        ]
        md.append(_table(["", *names], rows))
    if comparisons:
        md += [
            "",
            f"## {subject} minus each baseline, across training seeds (runs as the unit)\n",
        ]
        rows = [
            [f"{c['first']} − {c['second']}", c["metric"], f"{c['difference']:+.0f}", _interval(c),
             f"{c['n_first']} vs {c['n_second']}", f"{c['p_permutation']:.2f}", _verdict(c)]
            for c in comparisons
        ]  # fmt: skip
        header = ["", "metric", "difference", "bootstrap 95% interval", "runs", "permutation p", "verdict"]
        md.append(_table(header, rows))
    if paired:
        md += [
            "",
            f"## {subject} minus each baseline, paired over shared test conditions "
            "(TorchRL `paired_comparison`)\n",
        ]
        md.append(
            "A condition is a (cell, episode seed) pair where every run kept its episodes, else a cell "
            "(`unit`); each side is the mean over its runs. The interval covers evaluation conditions, "
            "not training seeds.\n"
        )
        rows = [
            [f"{c['first']} − {c['second']}", f"{c['conditions_of']} ({c['conditions']} × {c['unit']})",
             f"{c['difference']:+.0f}", _interval(c), f"{c['probability_of_improvement']:.2f}", _verdict(c)]
            for c in paired
        ]  # fmt: skip
        header = ["", "conditions", "mean difference", "95% interval", "P(first > second)", "verdict"]
        md.append(_table(header, rows))

    plots = _plots(out, training)
    payload = {
        "sweeps": {k: None if v is None else str(v) for k, v in sweeps.items()},
        "timing": timing,
        "scores": {f"{lb}|seed={seed}": s for (lb, seed), s in sorted(scores.items())},
        "nominal_gait": {f"{lb}|seed={seed}": g for (lb, seed), g in sorted(gait.items())},
        "per_algorithm": per_algo,
        "action_perturbations": action_stats,
        "across_seeds": comparisons,
        "paired": paired,
        "plots": [p.name for p in plots],
    }
    (out / "results.md").write_text("\n".join(md) + "\n")
    (out / "results.json").write_text(json.dumps(payload, indent=1, default=float))
    return payload


def main(argv: list[str] | None = None) -> int:
    """CLI: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=Path, required=True, help="the training sweep folder")
    parser.add_argument(
        "--grid", type=Path, required=True, help="the mass × friction evaluation sweep folder"
    )
    parser.add_argument("--actions", type=Path, help="the action-perturbation evaluation sweep folder")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--subject", default="EAR-DDPG")
    parser.add_argument("--reference", default="AR-DDPG (1:1)")
    args = parser.parse_args(argv)
    for name in ("train", "grid", "actions"):
        path = getattr(args, name)
        if path is not None and not path.is_dir():
            parser.error(f"--{name} {path} is not a folder")
    payload = write_report(
        args.train,
        args.grid,
        args.out,
        actions_dir=args.actions,
        subject=args.subject,
        reference=args.reference,
    )
    print(f"[torchrl_robust] report -> {args.out / 'results.md'} ({len(payload['scores'])} runs scored)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
