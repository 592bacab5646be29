"""Headless matplotlib plots of a sweep summary: heatmaps, mass curves, learning curves."""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from torchrl_robust.evaluation.stats import mean_ci
from torchrl_robust.evaluation.summary import ordered_labels

__all__ = ["plot_heatmaps", "plot_learning_curves", "plot_mass_curves", "plot_summary", "read_summary"]


def read_summary(path: str | Path) -> list[dict]:
    """Rows of a ``summary.csv`` with numbers parsed; rows not ``ok`` (failed, unfinished, ...) dropped."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r["status"] != "ok" or not r["return_mean"]:
                continue
            for key in ("alpha", "mass", "friction", "level", "return_mean"):
                r[key] = float(r[key])
            rows.append(r)
    return rows


def _labels(rows: list[dict]) -> list[str]:
    return ordered_labels(r["label"] for r in rows)


def _cell_means(rows: list[dict], label: str) -> dict[tuple[float, float], list[float]]:
    cells = defaultdict(list)
    for r in rows:
        if r["label"] == label and r["perturbation"] == "none":
            cells[(r["mass"], r["friction"])].append(r["return_mean"])
    return cells


def plot_heatmaps(rows: list[dict], out: str | Path) -> Path | None:
    """Figure-1-style heatmaps: one panel per algorithm, mass × friction, one shared colour scale."""
    rows = [r for r in rows if r["perturbation"] == "none"]
    masses = sorted({r["mass"] for r in rows})
    frictions = sorted({r["friction"] for r in rows})
    if not rows or (len(masses) < 2 and len(frictions) < 2):
        return None
    labels = _labels(rows)
    grids = {}
    for label in labels:
        cells = _cell_means(rows, label)
        grid = np.full((len(frictions), len(masses)), np.nan)
        for (m, f), values in cells.items():
            grid[frictions.index(f), masses.index(m)] = np.mean(values)
        grids[label] = grid
    vmin = np.nanmin([np.nanmin(g) for g in grids.values()])
    vmax = np.nanmax([np.nanmax(g) for g in grids.values()])
    fig, axes = plt.subplots(
        1,
        len(labels),
        figsize=(1.5 + max(3.2, 0.55 * len(masses)) * len(labels), 1.5 + max(2.0, 0.5 * len(frictions))),
        squeeze=False,
    )
    image = None
    for ax, label in zip(axes[0], labels):
        grid = grids[label]
        image = ax.imshow(grid, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")
        ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
        ax.set_yticks(range(len(frictions)), [f"{f:g}" for f in frictions], fontsize=7)
        ax.set_xlabel("body mass ×")
        if ax is axes[0][0]:  # one y label for the row of panels
            ax.set_ylabel("friction ×")
        seeds = max((len(v) for v in _cell_means(rows, label).values()), default=0)
        ax.set_title(f"{label} ({seeds} seed{'s' if seeds != 1 else ''})", fontsize=9)
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if math.isnan(grid[i, j]):
                    continue
                shade = (grid[i, j] - vmin) / (vmax - vmin + 1e-12)
                ax.text(
                    j,
                    i,
                    f"{grid[i, j]:.0f}",
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="black" if shade > 0.6 else "white",
                )
    envs = sorted({r["env"] for r in rows})
    alphas = sorted({r["alpha"] for r in rows})
    fig.suptitle(
        f"{', '.join(envs)}: evaluation return (α_train = {', '.join(f'{a:g}' for a in alphas)})", fontsize=10
    )
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label="return")
    path = Path(out) / "heatmaps.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_mass_curves(rows: list[dict], out: str | Path, friction: float = 1.0) -> Path | None:
    """Return vs body-mass factor at ``friction``, one line per algorithm, 95% CI band over seeds."""
    rows = [r for r in rows if r["perturbation"] == "none" and r["friction"] == friction]
    if len({r["mass"] for r in rows}) < 2:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for label in _labels(rows):
        cells = _cell_means(rows, label)
        masses = sorted(m for m, _ in cells)
        stats = [mean_ci(cells[(m, friction)]) for m in masses]
        if all(s["n"] == 1 for s in stats):  # one seed: the band is the episodes' CI of that run
            episode_ci = {r["mass"]: r for r in rows if r["label"] == label}
            for m, s in zip(masses, stats):
                s["ci_low"] = float(episode_ci[m].get("ci_low") or "nan")
                s["ci_high"] = float(episode_ci[m].get("ci_high") or "nan")
        mean = np.array([s["mean"] for s in stats])
        (line,) = ax.plot(masses, mean, marker="o", label=label)
        low = np.array([s["ci_low"] for s in stats])
        if not np.isnan(low).all():
            # the band takes its line's colour (fills draw from their own colour cycle)
            ax.fill_between(masses, low, [s["ci_high"] for s in stats], alpha=0.2, color=line.get_color())
    counts = {len(v) for label in _labels(rows) for v in _cell_means(rows, label).values()}
    seeds = max(counts) if len(counts) == 1 else f"{min(counts)}–{max(counts)}"
    ax.set_xlabel("body mass ×")
    ax.set_ylabel("evaluation return")
    band = "95% CI over seeds" if max(counts) > 1 else "95% CI over episodes"
    envs = ", ".join(sorted({r["env"] for r in rows}))
    ax.set_title(f"{envs}, friction × {friction:g} ({seeds} seed{'s' if max(counts) != 1 else ''}, {band})")
    ax.legend()
    path = Path(out) / "mass_curves.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


# titles for the metric keys the reports plot (others keep their key)
_CURVE_TITLES = {
    "eval/return": "Learning curves: deterministic return at nominal dynamics",
    "eval/q_bias_ratio": "Critic calibration: Q(s, π(s)) / realised discounted return",
    "eval/q_bias": "Critic calibration: Q(s, π(s)) − realised discounted return",
}


def plot_learning_curves(
    run_dirs: dict[str, list[Path]],
    out: str | Path,
    *,
    key: str = "eval/return",
    name: str = "learning_curves.png",
    ylabel: str = "evaluation return (nominal)",
) -> Path | None:
    """``key`` (``eval/return``) against frames from each run's ``metrics.csv``: mean over seeds, 95% CI band.

    ``key="eval/q_bias_ratio"`` (with another ``name``) draws the critics' calibration curves.
    """
    fig, ax = plt.subplots(figsize=(6, 4))
    drew = False
    seen: list[float] = []  # every run's evaluations: the y range (a 2-seed t band runs far past it)
    for label, dirs in run_dirs.items():
        curves = []
        for d in dirs:
            path = Path(d) / "metrics.csv"
            if not path.exists():
                continue
            with open(path, newline="") as f:
                pts = [
                    (int(r["step"]), float(r["value"]))
                    for r in csv.DictReader(f)
                    if r["key"] == key and r["value"] not in ("", "nan")
                ]
            if pts:
                curves.append(dict(pts))
        if not curves:
            continue
        steps = sorted(set.intersection(*(set(c) for c in curves)))
        stats = [mean_ci([c[s] for c in curves]) for s in steps]
        seen += [c[s] for c in curves for s in steps]
        (line,) = ax.plot(
            steps,
            [s["mean"] for s in stats],
            label=f"{label} ({len(curves)} seed{'s' if len(curves) != 1 else ''})",
        )
        if len(curves) > 1:
            low, high = [s["ci_low"] for s in stats], [s["ci_high"] for s in stats]
            ax.fill_between(steps, low, high, alpha=0.2, color=line.get_color())
        drew = True
    if not drew:
        plt.close(fig)
        return None
    margin = 0.05 * (max(seen) - min(seen) or 1.0)
    ax.set_ylim(min(seen) - margin, max(seen) + margin)
    ax.set_xlabel("frames")
    ax.set_ylabel(ylabel)
    title = _CURVE_TITLES.get(key, key)
    ax.set_title(f"{title}\n(mean over seeds; band: 95% CI, clipped to the runs' range)", fontsize=9)
    # beside the axes, not over the curves
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8)
    path = Path(out) / name
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_profiles(profiles: dict, out: str | Path) -> Path | None:
    """Performance profiles (:func:`~.analysis.grid_aggregates`): the share of run × cell scores above τ."""
    taus = profiles.get("tau")
    if not taus:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, p in profiles.items():
        if label in ("tau", "cells"):
            continue
        (line,) = ax.plot(taus, p["fraction"], label=label)
        ax.fill_between(taus, p["ci_low"], p["ci_high"], alpha=0.2, color=line.get_color())
    ax.set_xlabel("return τ")
    ax.set_ylabel("fraction of run × cell scores > τ")
    ax.set_title(
        f"performance profiles over {profiles['cells']} mass × friction cells (95% bands)", fontsize=9
    )
    ax.legend()
    path = Path(out) / "performance_profiles.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_summary(summary_csv: str | Path, out: str | Path) -> list[Path]:
    """All plots a summary supports, written next to it; returns their paths."""
    rows = read_summary(summary_csv)
    runs: dict[str, set[Path]] = defaultdict(set)
    for r in rows:
        if r.get("run_dir"):
            runs[r["label"]].add(Path(r["run_dir"]))
    paths = [
        plot_heatmaps(rows, out),
        plot_mass_curves(rows, out),
        plot_learning_curves({k: sorted(v) for k, v in runs.items()}, out),
    ]
    return [p for p in paths if p is not None]
