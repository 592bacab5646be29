"""Gather a sweep folder into ``summary.csv`` / ``summary.json`` and plots.

``python -m torchrl_robust.evaluation <sweep dir>`` rebuilds both from the
job folders (each holding ``grid.json`` for an evaluation job, ``result.json`` for a
training job); a job folder with neither is listed as failed. The same runs at
the end of every multirun through :class:`SummaryCallback`.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from torchrl_robust.algorithms import label_of
from torchrl_robust.evaluation.stats import mean_ci

__all__ = [
    "LABEL_ORDER",
    "SUMMARY_COLUMNS",
    "SummaryCallback",
    "algo_label",
    "collect_rows",
    "ordered_labels",
    "write_summary",
]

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
    "run_dir",
    "error",
]


def algo_label(algo: str, update_ratio: int | None = None, schedule: str | None = None) -> str:
    """A display name: ``"AR-DDPG (10:1)"``, ``"AR-DDPG (1:1, alternate)"``, ``"EAR-DDPG"``, ``"DDPG"``.

    Asks the algorithm object (:func:`torchrl_robust.algorithms.label_of`); the default
    schedule (``extra``) is left out, ``alternate`` is named, so the two are never pooled.
    """
    return label_of({"algo": algo, "update_ratio": update_ratio, "schedule": schedule})


# display order of the algorithms in tables and plots; other labels follow, sorted
LABEL_ORDER = ("DDPG", "AR-DDPG (10:1)", "AR-DDPG (1:1)", "AR-DDPG", "EAR-DDPG")


def ordered_labels(labels) -> list[str]:
    """The distinct ``labels`` in :data:`LABEL_ORDER`, unknown ones after them.

    Examples:
        >>> ordered_labels(["EAR-DDPG", "X", "DDPG", "EAR-DDPG"])
        ['DDPG', 'EAR-DDPG', 'X']
    """
    labels = set(labels)
    return [lb for lb in LABEL_ORDER if lb in labels] + sorted(labels - set(LABEL_ORDER))


def _job_dirs(sweep_dir: Path) -> list[Path]:
    return sorted(p.parent.parent for p in sweep_dir.glob("*/.hydra/overrides.yaml"))


def _rows_of_job(job: Path) -> list[dict[str, Any]]:
    base = {"job": job.name}
    grid = job / "grid.json"
    if grid.exists():
        rows = []
        for run in json.loads(grid.read_text())["runs"]:
            info = run["run"]
            for cell in run["rows"]:
                rows.append(
                    {
                        **base,
                        "status": "ok",
                        "algo": info["algo"],
                        "label": algo_label(info["algo"], info.get("update_ratio"), info.get("schedule")),
                        "alpha": info["alpha"],
                        "seed": info["seed"],
                        "env": info["env"],
                        "mass": cell["mass"],
                        "friction": cell["friction"],
                        "perturbation": cell["kind"],
                        "level": cell["level"],
                        "return_mean": cell["return_mean"],
                        "return_std": cell["return_std"],
                        "ci_low": cell["ci_low"],
                        "ci_high": cell["ci_high"],
                        "episodes": cell["episodes"],
                        "run_dir": info["run_dir"],
                    }
                )
        return rows
    result = job / "result.json"
    if result.exists():
        r = json.loads(result.read_text())
        return [
            {
                **base,
                "status": "ok" if r.get("status") == "complete" else r.get("status"),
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
    status_file = job / "job_status.json"
    if not status_file.exists():
        return [{**base, "status": "incomplete", "error": f"no result yet (overrides: {overrides})"}]
    error = json.loads(status_file.read_text()).get("error") or "no grid.json or result.json"
    error = f"{error} (overrides: {overrides})"
    log = next(iter(job.glob("*.log")), None)
    if log is not None and log.stat().st_size:
        error += f"; log tail: {log.read_text()[-300:]!r}"
    return [{**base, "status": "failed", "error": error}]


def collect_rows(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """One row per run × cell (and one ``failed`` row per job without results)."""
    sweep_dir = Path(sweep_dir)
    return [row for job in _job_dirs(sweep_dir) for row in _rows_of_job(job)]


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


def write_summary(sweep_dir: str | Path, *, plots: bool = True) -> dict[str, Any]:
    """Writes ``summary.csv``, ``summary.json`` (and PNG plots) at ``sweep_dir``; returns the JSON content."""
    sweep_dir = Path(sweep_dir)
    rows = collect_rows(sweep_dir)
    # atomic: concurrent jobs refresh the summary from their own processes
    tmp = sweep_dir / f".summary.csv.{os.getpid()}.tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, sweep_dir / "summary.csv")
    failed = sorted({r["job"] for r in rows if r["status"] != "ok"})
    payload = {
        "sweep_dir": str(sweep_dir),
        "jobs": len(_job_dirs(sweep_dir)),
        "failed_jobs": failed,
        "rows": len(rows),
        "by_algorithm": _aggregate(rows),
    }
    if plots and any(r["status"] == "ok" for r in rows):
        from torchrl_robust.evaluation.plots import plot_summary

        payload["plots"] = [str(p) for p in plot_summary(sweep_dir / "summary.csv", sweep_dir)]
    tmp = sweep_dir / f".summary.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(payload, indent=2, default=float))
    os.replace(tmp, sweep_dir / "summary.json")
    return payload


class SummaryCallback(Callback):
    """Hydra callback: keeps the sweep's summary current and draws the plots when a multirun ends.

    After every job (in the job's process) it records the job's status in
    ``job_status.json`` and rewrites the summary without plots, so a sweep whose
    multirun aborts on a failed job still has a summary listing it as failed; at
    the end of the multirun it rewrites the summary with plots.
    """

    def on_job_end(self, config, job_return, **kwargs) -> None:
        """Records the job's status and refreshes the summary (multirun jobs only)."""
        from hydra.core.utils import JobStatus
        from hydra.types import RunMode

        if config.hydra.mode != RunMode.MULTIRUN:
            return
        job_dir = Path(config.hydra.runtime.output_dir)
        failed = job_return.status == JobStatus.FAILED
        status = {
            "status": "failed" if failed else "ok",
            "error": repr(job_return._return_value) if failed else None,
        }
        tmp = job_dir / "job_status.json.tmp"
        tmp.write_text(json.dumps(status))
        os.replace(tmp, job_dir / "job_status.json")
        write_summary(Path(config.hydra.sweep.dir), plots=False)

    def on_multirun_end(self, config, **kwargs) -> None:
        """Gathers every job folder of the sweep (failed jobs included)."""
        payload = write_summary(Path(config.hydra.sweep.dir))
        print(
            f"[torchrl_robust] summary of {payload['jobs']} jobs ({len(payload['failed_jobs'])} failed): "
            f"{Path(config.hydra.sweep.dir) / 'summary.csv'}"
        )


def main(argv: list[str] | None = None) -> int:
    """CLI: rebuild ``summary.csv``, ``summary.json`` and plots of a sweep folder."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        parser.error(f"{args.sweep_dir} is not a folder")
    payload = write_summary(args.sweep_dir, plots=not args.no_plots)
    print(json.dumps({k: payload[k] for k in ("jobs", "failed_jobs", "rows")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
