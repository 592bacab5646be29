"""The evaluation job ``run.py`` runs when ``checkpoint=`` is set: a grid over one or more runs."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

from torchrl_robust.config import Config
from torchrl_robust.evaluation.grid import evaluate_grid
from torchrl_robust.evaluation.sweep import GRID_FILE, read_grid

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


def _grid_request(cfg: Config) -> dict[str, Any]:
    """What a grid job's result depends on, besides the checkpoints (``workers`` does not)."""
    g = cfg.grid
    return {
        "masses": [float(m) for m in g.masses],
        "frictions": [float(f) for f in g.frictions],
        "perturbations": [str(p) for p in g.perturbations],
        "episodes": int(g.episodes),
        "seed": int(g.seed),
        "scale_inertia": bool(g.scale_inertia),
    }


def _finished(out_dir: Path, checkpoint: str, request: dict, runs: list[Path]) -> dict | None:
    """The job's earlier ``grid.json`` if it answers the same request on the same checkpoints."""
    from torchrl_robust.trainers.checkpoint import CheckpointManager

    payload = read_grid(out_dir)
    if payload is None:
        return None
    if payload.get("checkpoint") != checkpoint or payload.get("grid") != request:
        return None
    done = {(r["run"]["run_dir"], r["run"]["frames"]) for r in payload["runs"]}
    now = set()
    for run_dir in runs:
        loaded = CheckpointManager(run_dir / "checkpoints").load()
        now.add((str(run_dir), None if loaded is None else int(loaded[0]["run_state"]["frames"])))
    return payload if done == now else None


def run_grid_job(cfg: Config, out_dir: str | Path) -> dict[str, Any]:
    """Evaluates every run under ``cfg.checkpoint`` on ``cfg.grid``; writes ``grid.json`` and ``grid.csv``.

    With ``cfg.resume`` (the default), a job folder whose ``grid.json`` already answers
    the same grid on the same checkpoints (same runs, same frame counts) is not
    evaluated again: rerunning an interrupted evaluation sweep into the same
    ``hydra.sweep.dir`` only does the jobs that did not finish.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    g = cfg.grid
    request = _grid_request(cfg)
    run_dirs = find_runs(cfg.checkpoint)
    if cfg.resume and (payload := _finished(out_dir, str(cfg.checkpoint), request, run_dirs)) is not None:
        payload["reused"] = True
        return payload
    runs = []
    for run_dir in run_dirs:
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
    payload = {"checkpoint": str(cfg.checkpoint), "grid": request, "runs": runs}
    tmp = out_dir / f"{GRID_FILE}.tmp"
    tmp.write_text(json.dumps(payload, indent=1, default=float))
    with open(out_dir / "grid.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=_GRID_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for run in runs:
            for row in run["rows"]:
                writer.writerow({**run["run"], **row})
    os.replace(tmp, out_dir / GRID_FILE)  # last: its presence marks the job as done
    return payload
