r"""The one reader of sweep folders: a Hydra sweep's job folders and the records their jobs wrote.

A sweep folder (a live multirun, or a study's record in git: the same layout) holds one
folder per job, marked by Hydra's ``.hydra/overrides.yaml``. A training job writes
:data:`RESULT_FILE` (``result.json``), an evaluation job (``checkpoint=`` set) writes
:data:`GRID_FILE` (``grid.json``), and the summary callback a ``job_status.json``. The
summary, the study report, the record and the evaluation job's resume check all read
those files through this module, which imports nothing else of the package (the bottom
layer of :mod:`torchrl_robust.evaluation`).

Examples:
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> sweep = Path(tempfile.mkdtemp())
    >>> (sweep / "0_run" / ".hydra").mkdir(parents=True)
    >>> _ = (sweep / "0_run" / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
    >>> [p.name for p in job_dirs(sweep)], read_grid(sweep / "0_run")
    (['0_run'], None)
    >>> grid = {"runs": [{"run": {"algo": "ddpg", "seed": 0}, "episode_seeds": [7],
    ...                   "rows": [{"mass": 1.0, "kind": "none", "returns": [5.0]}]}]}
    >>> _ = (sweep / "0_run" / GRID_FILE).write_text(json.dumps(grid))
    >>> evaluation_records(sweep)
    [{'algo': 'ddpg', 'seed': 0, 'mass': 1.0, 'kind': 'none', 'returns': [5.0], 'episode_seeds': [7]}]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = [
    "GRID_FILE",
    "JOB_STATUS_FILE",
    "RESULT_FILE",
    "evaluation_records",
    "grid_records",
    "job_dirs",
    "read_grid",
    "read_job_status",
    "read_result",
    "training_records",
]

GRID_FILE = "grid.json"
RESULT_FILE = "result.json"
JOB_STATUS_FILE = "job_status.json"


def job_dirs(sweep_dir: str | Path) -> list[Path]:
    """The job folders of a sweep (those with ``.hydra/overrides.yaml``), sorted by name."""
    return sorted(p.parent.parent for p in Path(sweep_dir).glob("*/.hydra/overrides.yaml"))


def _read_json(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.exists() else None


def read_grid(job_dir: str | Path) -> dict[str, Any] | None:
    """An evaluation job's parsed ``grid.json`` (``checkpoint``, ``grid``, ``runs``), else ``None``."""
    return _read_json(Path(job_dir) / GRID_FILE)


def read_result(job_dir: str | Path) -> dict[str, Any] | None:
    """A training job's parsed ``result.json``, ``None`` where absent (unfinished, or not a training job)."""
    return _read_json(Path(job_dir) / RESULT_FILE)


def read_job_status(job_dir: str | Path) -> dict[str, Any] | None:
    """The ``job_status.json`` the summary callback wrote when the job ended, ``None`` where absent."""
    return _read_json(Path(job_dir) / JOB_STATUS_FILE)


def grid_records(job_dir: str | Path) -> list[dict[str, Any]] | None:
    """One flat record per run × cell of an evaluation job, ``None`` where it has no ``grid.json``.

    A record is the run's fields (``algo``, ``seed``, ``alpha``, ``run_dir``, ...), the
    cell's (``mass``, ``friction``, ``kind``, ``level``, ``returns``, ``return_mean``, ...)
    and the run's ``episode_seeds``: the pairing key of episodes across runs and cells.
    """
    grid = read_grid(job_dir)
    if grid is None:
        return None
    return [
        {**run["run"], **cell, "episode_seeds": run.get("episode_seeds")}
        for run in grid["runs"]
        for cell in run["rows"]
    ]


def evaluation_records(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """:func:`grid_records` of every evaluation job of a sweep, in job order."""
    return [rec for job in job_dirs(sweep_dir) for rec in grid_records(job) or ()]


def training_records(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """Each training job's ``result.json``, ``run_dir`` set to its job folder (jobs without one skipped)."""
    return [
        {**result, "run_dir": str(job)}
        for job in job_dirs(sweep_dir)
        if (result := read_result(job)) is not None
    ]
