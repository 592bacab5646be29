"""The evaluation job ``run.py`` runs when ``checkpoint=`` is set: a grid over one or more runs."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

from torchrl_robust.config import Config
from torchrl_robust.evaluation.grid import evaluate_grid

__all__ = ["find_runs", "run_grid_job"]

_GRID_COLUMNS = ["algo", "alpha", "seed", "env", "mass", "friction", "kind", "level",
                 "return_mean", "return_std", "ci_low", "ci_high", "episodes", "run_dir"]  # fmt: skip


def find_runs(path: str | Path) -> list[Path]:
    """``path`` itself if it is a run directory, else every run directory below it (sorted)."""
    path = Path(path)
    if (path / "config.yaml").exists() and (path / "checkpoints").exists():
        return [path]
    runs = sorted(p.parent for p in path.rglob("config.yaml") if (p.parent / "checkpoints").exists())
    if not runs:
        raise FileNotFoundError(
            f"checkpoint={str(path)!r} holds no run directory (a folder with config.yaml and checkpoints/)."
        )
    return runs


def run_grid_job(cfg: Config, out_dir: str | Path) -> dict[str, Any]:
    """Evaluates every run under ``cfg.checkpoint`` on ``cfg.grid``; writes ``grid.json`` and ``grid.csv``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    g = cfg.grid
    runs = []
    for run_dir in find_runs(cfg.checkpoint):
        runs.append(
            evaluate_grid(
                run_dir,
                masses=g.masses,
                frictions=g.frictions,
                perturbations=g.perturbations,
                episodes=g.episodes,
                seed=g.seed,
                workers=g.workers,
                scale_inertia=g.scale_inertia,
            )
        )
    payload = {"checkpoint": str(cfg.checkpoint), "runs": runs}
    tmp = out_dir / "grid.json.tmp"
    tmp.write_text(json.dumps(payload, indent=1, default=float))
    with open(out_dir / "grid.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=_GRID_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for run in runs:
            for row in run["rows"]:
                writer.writerow({**run["run"], **row})
    os.replace(tmp, out_dir / "grid.json")  # last: its presence marks the job as done
    return payload
