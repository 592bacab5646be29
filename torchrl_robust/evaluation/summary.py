"""Gather a sweep folder into ``summary.csv`` / ``summary.json``: one row per run × cell, means over seeds.

The aggregation layer of :mod:`torchrl_robust.evaluation`: it reads job folders through
:mod:`~torchrl_robust.evaluation.sweep` (``grid.json`` for an evaluation job,
``result.json`` for a training job; a job folder with neither is listed as failed or
incomplete) and draws nothing itself. Plots sit above it
(:mod:`~torchrl_robust.evaluation.plots`), and the Hydra callback and the
``python -m torchrl_robust.evaluation <sweep dir>`` CLI on top
(:mod:`~torchrl_robust.evaluation.summarize`) call both.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from torchrl_robust.config import algo_label_of
from torchrl_robust.evaluation.stats import mean_ci
from torchrl_robust.evaluation.sweep import (
    GRID_FILE,
    JOB_STATUS_FILE,
    RESULT_FILE,
    RUN_CHECKS,
    EvaluationWarning,
    evaluation_records,
    job_dirs,
    read_job_status,
    read_result,
)

__all__ = [
    "LABEL_ORDER",
    "SUMMARY_COLUMNS",
    "algo_label",
    "collect_rows",
    "ordered_labels",
    "write_summary",
    "write_summary_csv",
]

#: The columns of a sweep's ``summary.csv``, one row per run × cell.
SUMMARY_COLUMNS = [
    "status",
    "job",
    "algo",
    "label",
    "alpha",
    "seed",
    "env",
    "mass",
    "friction",
    "perturbation",
    "level",
    "return_mean",
    "return_std",
    "ci_low",
    "ci_high",
    "episodes",
    "complete",
    "frames",
    *RUN_CHECKS,
    "run_dir",
    "error",
]


def algo_label(algo: str, update_ratio: int | None = None, schedule: str | None = None) -> str:
    """A display name: ``"AR-DDPG (10:1)"``, ``"AR-DDPG (1:1, alternate)"``, ``"EAR-DDPG"``, ``"DDPG"``.

    Asks the algorithm's schema (:func:`torchrl_robust.config.algo_label_of`, no torch: the sweep summary
    callback, built by Hydra for every run.py command, uses it); the default schedule (``extra``) is left
    out, ``alternate`` is named, so the two are never pooled.
    """
    return algo_label_of({"algo": algo, "update_ratio": update_ratio, "schedule": schedule})


#: display order of the algorithms in tables and plots; other labels follow, sorted
LABEL_ORDER = ("DDPG", "AR-DDPG (10:1)", "AR-DDPG (1:1)", "AR-DDPG", "EAR-DDPG")


def ordered_labels(labels) -> list[str]:
    """The distinct ``labels`` in :data:`LABEL_ORDER`, unknown ones after them.

    Examples:
        >>> ordered_labels(["EAR-DDPG", "X", "DDPG", "EAR-DDPG"])
        ['DDPG', 'EAR-DDPG', 'X']
    """
    labels = set(labels)
    return [lb for lb in LABEL_ORDER if lb in labels] + sorted(labels - set(LABEL_ORDER))


# the fields of a run × cell record (:func:`~torchrl_robust.evaluation.sweep.grid_records`) a row keeps
_CELL_FIELDS = ("status", "algo", "alpha", "seed", "env", "mass", "friction", "level", "return_mean",
                "return_std", "ci_low", "ci_high", "episodes", "complete", "frames", *RUN_CHECKS,
                "run_dir")  # fmt: skip


def _lacks(missing: list[tuple], total: int) -> str:
    """``"lacks 1 of the sweep's 6 cells (mass 1.5, friction 1, none)"``, the first five cells named."""

    def cell(c: tuple) -> str:
        kind, level, mass, friction = c
        return f"mass {mass:g}, friction {friction:g}, " + (kind if kind == "none" else f"{kind}:{level:g}")

    more = "; ..." if len(missing) > 5 else ""
    return f"lacks {len(missing)} of the sweep's {total} cells ({'; '.join(map(cell, missing[:5]))}{more})"


def _partial_runs(records: list[dict[str, Any]]) -> dict[str, tuple[list[tuple], int]]:
    """``run_dir`` → (the cells it lacks, the sweep's cell count) for each ``ok`` run without every cell.

    The sweep's cells are those some ``ok`` run of it was evaluated on (a run's cells may come
    from several jobs).
    """
    have: dict[str, set] = defaultdict(set)
    for rec in records:
        if rec["status"] == "ok" and "kind" in rec:
            have[rec["run_dir"]].add((rec["kind"], rec["level"], rec["mass"], rec["friction"]))
    cells = set().union(*have.values())
    return {run: (sorted(cells - got), len(cells)) for run, got in have.items() if got != cells}


def _why_excluded(record: dict[str, Any]) -> str | None:
    status = record.get("status")
    if status == "partial":
        return (
            f"partial: {_lacks(*record['missing_cells'])}, which other runs have: left out of the means, so "
            "that every cell's mean is over the same runs; evaluate it on the whole grid"
        )
    if status == "duplicate":
        return f"duplicate of {record.get('duplicate_of')} (the same run config; that one is counted)"
    if status == "unfinished":
        return f"unfinished: a checkpoint at {record.get('frames')} frames (grid.allow_incomplete=false)"
    return record.get("error")


def _eval_row(job: Path, record: dict[str, Any]) -> dict[str, Any]:
    label = None if record.get("algo") is None else algo_label(record["algo"], record.get("update_ratio"),
                                                                record.get("schedule"))  # fmt: skip
    fields = {k: record.get(k) for k in _CELL_FIELDS}
    return {"job": job.name, **fields, "label": label, "perturbation": record.get("kind"),
            "error": _why_excluded(record)}  # fmt: skip


def _rows_of_job(job: Path, records: list[dict[str, Any]] | None) -> list[dict[str, Any]]:
    base = {"job": job.name}
    if records:
        return [_eval_row(job, rec) for rec in records]
    r = read_result(job)
    if r is not None:
        return [
            {
                **base,
                "status": "ok" if r.get("status") == "complete" else r.get("status"),
                "complete": r.get("status") == "complete",
                "frames": r.get("frames"),
                # the training's own final checks (on its evaluation seeds), where it wrote them
                "q_bias": r.get("final_q_bias"),
                "q_bias_ratio": r.get("final_q_bias_ratio"),
                "attack_drop": r.get("final_attack_drop"),
                "attack_search": r.get("attack_search"),
                "algo": r["algo"],
                "label": algo_label(r["algo"], r.get("update_ratio"), r.get("schedule")),
                "alpha": r["alpha"],
                "seed": r["seed"],
                "env": r["env"],
                "mass": 1.0,
                "friction": 1.0,
                "perturbation": "none",
                "level": 0.0,
                "return_mean": r.get("final_eval_return"),
                "return_std": r.get("final_eval_return_std"),
                "episodes": r.get("eval_episodes"),
                "run_dir": str(job),
            }
        ]
    overrides = (job / ".hydra" / "overrides.yaml").read_text().strip().replace("\n", " ")
    status = read_job_status(job)
    if status is None:
        return [{**base, "status": "incomplete", "error": f"no result yet (overrides: {overrides})"}]
    error = status.get("error") or "no grid.json or result.json"
    error = f"{error} (overrides: {overrides})"
    log = next(iter(job.glob("*.log")), None)
    if log is not None and log.stat().st_size:
        error += f"; log tail: {log.read_text()[-300:]!r}"
    return [{**base, "status": "failed", "error": error}]


def collect_rows(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """One row per run × cell (and one ``failed`` row per job, or evaluated run, without results).

    An evaluated run's rows carry its ``status`` (``ok``, ``unfinished``, ``duplicate``
    across the whole sweep, ``failed``: :func:`~torchrl_robust.evaluation.sweep.evaluation_records`),
    ``complete``, ``frames`` and its checks (:data:`~torchrl_robust.evaluation.sweep.RUN_CHECKS`);
    ``error`` says why a row is left out of the means. An ``ok`` run that lacks a cell some
    other ``ok`` run of the sweep has (a job evaluated on a smaller grid, one not finished
    yet) is ``partial``, with an :class:`~.sweep.EvaluationWarning` naming it and the cells:
    averaged in, it would make the means of the cells it has over more runs than those of
    the cells it lacks (a heatmap of unlike cells).
    """
    records = evaluation_records(sweep_dir)
    partial = _partial_runs(records)
    for run_dir, (missing, total) in partial.items():
        warnings.warn(
            f"{run_dir} {_lacks(missing, total)} that other runs of {sweep_dir} have: it is marked partial "
            "and left out of the summary's means and plots. Evaluate it on the sweep's whole grid.",
            EvaluationWarning,
            stacklevel=2,
        )
    by_job: dict[str, list[dict[str, Any]]] = {}
    for rec in records:
        if rec["status"] == "ok" and rec["run_dir"] in partial:
            rec = {**rec, "status": "partial", "missing_cells": partial[rec["run_dir"]]}
        by_job.setdefault(rec["job"], []).append(rec)
    return [row for job in job_dirs(sweep_dir) for row in _rows_of_job(job, by_job.get(job.name))]


def _aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Across seeds: per (label, env, α, mass, friction, perturbation, level), mean of run means and CI."""
    groups: dict[tuple, list[float]] = {}
    for r in rows:
        if r["status"] != "ok" or r.get("return_mean") is None:
            continue
        key = (r["label"], r["env"], r["alpha"], r["mass"], r["friction"], r["perturbation"], r["level"])
        groups.setdefault(key, []).append(float(r["return_mean"]))
    out = []
    for key, values in sorted(groups.items()):
        stats = mean_ci(values)
        out.append(
            dict(
                zip(["label", "env", "alpha", "mass", "friction", "perturbation", "level"], key, strict=True),
                seeds=stats["n"],
                return_mean=stats["mean"],
                ci_low=stats["ci_low"],
                ci_high=stats["ci_high"],
            )
        )
    return out


def _replace_atomically(path: Path, write: Callable[[Path], object]) -> None:
    # concurrent jobs refresh the summary from their own processes: write aside, then rename
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    os.replace(tmp, path)


def write_summary_csv(rows: Iterable[dict[str, Any]], path: str | Path) -> Path:
    """Writes summary rows (:func:`collect_rows`) as a CSV of :data:`SUMMARY_COLUMNS` at ``path``, atomically.

    Examples:
        >>> import tempfile
        >>> path = write_summary_csv([{"status": "ok", "label": "DDPG"}], Path(tempfile.mkdtemp()) / "s.csv")
        >>> path.read_text().splitlines()[1]
        'ok,,,DDPG,,,,,,,,,,,,,,,,,,,,,,,,,'
    """
    path = Path(path)

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)

    _replace_atomically(path, write)
    return path


def _inputs_fingerprint(sweep_dir: Path) -> str:
    """A digest of every file the summary reads (name, size, mtime) and of its columns.

    A job's log and ``.hydra/overrides.yaml`` are read only when it has no results (a failed job), so
    only then are they inputs: each run of a job rewrites them.
    """
    digest = hashlib.sha256(json.dumps(SUMMARY_COLUMNS).encode())
    for job in job_dirs(sweep_dir):
        results = [job / GRID_FILE, job / RESULT_FILE, *job.glob(f"seed-*/{RESULT_FILE}")]
        files = [*results, job / JOB_STATUS_FILE]
        if not any(f.exists() for f in results):
            files += [job / ".hydra" / "overrides.yaml", *sorted(job.glob("*.log"))]
        for f in files:
            if f.exists():
                stat = f.stat()
                digest.update(f"{f.relative_to(sweep_dir)}:{stat.st_size}:{stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def _up_to_date(sweep_dir: Path, inputs: str, *, plots: bool) -> dict[str, Any] | None:
    """The sweep's ``summary.json`` when it was written from exactly ``inputs`` (and has plots if asked)."""
    try:
        payload = json.loads((sweep_dir / "summary.json").read_text())
    except (FileNotFoundError, ValueError):
        return None
    if payload.get("inputs") != inputs or not (sweep_dir / "summary.csv").exists():
        return None
    drawn = payload.get("plots")
    missing = drawn is None or not all(Path(p).exists() for p in drawn)
    if plots and missing and payload.get("by_algorithm"):  # figures asked for, and something to draw
        return None
    return payload


def write_summary(
    sweep_dir: str | Path, *, plots: Callable[[Path, Path], list[Path]] | bool = False
) -> dict[str, Any]:
    """Writes ``summary.csv`` and ``summary.json`` at ``sweep_dir``; returns the JSON content.

    Args:
        sweep_dir: a sweep folder (:func:`~torchrl_robust.evaluation.sweep.job_dirs`).
        plots: ``False``, or a function ``(summary_csv, out_dir) -> paths`` that draws
            plots from the summary (e.g. :func:`~torchrl_robust.evaluation.plots.plot_summary`),
            called when some row is ``ok``; the paths go into ``summary.json``. The summary
            sits below the plots, so it does not import them:
            :func:`~torchrl_robust.evaluation.summarize.summarize_sweep` does both.
    """
    if plots is True:
        raise ValueError(
            "write_summary(plots=True): the summary no longer imports the plots; call "
            "torchrl_robust.evaluation.summarize_sweep(sweep_dir), or pass "
            "plots=torchrl_robust.evaluation.plots.plot_summary."
        )
    sweep_dir = Path(sweep_dir)
    inputs = _inputs_fingerprint(sweep_dir)
    if (done := _up_to_date(sweep_dir, inputs, plots=bool(plots))) is not None:
        return done  # a rerun that changed no job's files (every job resumed): nothing to rewrite
    rows = collect_rows(sweep_dir)
    write_summary_csv(rows, sweep_dir / "summary.csv")
    # an unfinished, duplicate or partial run was evaluated: its job did not fail, the run is left out
    excluded = ("unfinished", "duplicate", "partial")
    failed = sorted({r["job"] for r in rows if r["status"] != "ok" and r["status"] not in excluded})
    left_out = sorted({(r["job"], r["run_dir"], r["status"]) for r in rows if r["status"] in excluded})
    payload = {
        "sweep_dir": str(sweep_dir),
        "jobs": len(job_dirs(sweep_dir)),
        "failed_jobs": failed,
        "excluded_runs": [dict(zip(("job", "run_dir", "status"), r, strict=True)) for r in left_out],
        "rows": len(rows),
        "by_algorithm": _aggregate(rows),
        "inputs": inputs,
    }
    if plots and any(r["status"] == "ok" for r in rows):
        payload["plots"] = [str(p) for p in plots(sweep_dir / "summary.csv", sweep_dir)]
    text = json.dumps(payload, indent=2, default=float)
    _replace_atomically(sweep_dir / "summary.json", lambda tmp: tmp.write_text(text))
    return payload
