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
    >>> (record,) = evaluation_records(sweep)
    >>> record
    {'algo': 'ddpg', 'seed': 0, 'status': 'ok', 'mass': 1.0, 'kind': 'none', 'returns': [5.0], ...}
    >>> record["episode_seeds"], record["job"]
    ([7], '0_run')

A run of an evaluation job has a ``status`` (:data:`RUN_STATUSES`); only ``ok`` runs enter
a mean or a comparison. ``unfinished`` and ``duplicate`` runs are kept in the files, with
their numbers, so that what was left out stays visible.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from torchrl_robust.trainers.checkpoint_files import (
    CheckpointError,
    checkpoint_frames,
    newest_valid_checkpoint,
    run_complete,
)

__all__ = [
    "GRID_FILE",
    "JOB_STATUS_FILE",
    "RESULT_FILE",
    "RUN_CHECKS",
    "RUN_STATUSES",
    "EvaluationWarning",
    "base_status",
    "dir_key",
    "evaluated_checkpoint",
    "evaluation_records",
    "grid_records",
    "job_dirs",
    "mark_duplicates",
    "read_grid",
    "read_job_status",
    "read_result",
    "training_records",
]

#: An evaluation job's result, in its folder.
GRID_FILE = "grid.json"
#: A training run's result, in its folder.
RESULT_FILE = "result.json"
#: A job's status (``ok`` or ``failed`` with its error), in its folder.
JOB_STATUS_FILE = "job_status.json"

#: a run's status in an evaluation job: ``ok`` (counted), ``unfinished`` (an interrupted run's last
#: checkpoint, left out unless ``grid.allow_incomplete``), ``duplicate`` (another copy of the same
#: run config is kept), ``failed`` (not evaluated: ``error`` says why)
RUN_STATUSES = ("ok", "unfinished", "duplicate", "failed")

#: the per-run checks an evaluation writes into a run's info (the critic's calibration on the nominal
#: episodes, the vertex attack's realised drop at the run's α): every table carries them beside the returns
RUN_CHECKS = ("q_bias", "q_bias_ratio", "q_mean", "mc_return", "attack_drop", "attack_search",
              "judge_q_bias_ratio", "judge_attack_drop", "judge")  # fmt: skip

# the run fields that, with ``config_id`` (a hash of the training config, frames budget and
# bookkeeping left out), say two evaluated runs are the same experiment
_IDENTITY = ("algo", "update_ratio", "schedule", "alpha", "seed", "env", "config_id")


class EvaluationWarning(UserWarning):
    """An evaluated run is not counted as a finished one (unfinished, a duplicate, or failed)."""


def base_status(run: Mapping[str, Any], allow_incomplete: bool = False) -> str:
    """``failed``, ``unfinished`` (``complete`` is ``False`` and not ``allow_incomplete``) or ``ok``.

    A run whose record predates the ``complete`` field (``None``) is ``ok``: such records
    were only made of finished runs.

    Examples:
        >>> base_status({"complete": False}), base_status({"complete": False}, allow_incomplete=True)
        ('unfinished', 'ok')
        >>> base_status({"status": "failed"}), base_status({})
        ('failed', 'ok')
    """
    if run.get("status") == "failed":
        return "failed"
    return "unfinished" if run.get("complete") is False and not allow_incomplete else "ok"


def _rank(run: Mapping[str, Any]) -> tuple[bool, int]:
    # the copy kept: a finished one over an unfinished one, then the one trained longer
    return run.get("complete") is not False, int(run.get("frames") or 0)


def mark_duplicates(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Marks all but one of the runs that are the same experiment as ``duplicate``; returns those marked.

    Two runs are the same experiment when their algorithm (and its update ratio and
    schedule), α, seed, env and ``config_id`` agree (a record without ``config_id``
    compares the rest). Of each such group the finished run is kept, then the one with
    more frames, then the first; the others get ``status="duplicate"`` and
    ``duplicate_of`` (the kept run's ``run_dir``), with an :class:`EvaluationWarning`.
    ``failed`` runs take no part. The dicts are changed in place.

    Examples:
        >>> a = {"algo": "ddpg", "seed": 0, "frames": 1000, "complete": False, "run_dir": "a"}
        >>> b = {"algo": "ddpg", "seed": 0, "frames": 300, "complete": True, "run_dir": "b"}
        >>> import warnings
        >>> with warnings.catch_warnings(record=True):
        ...     [r["run_dir"] for r in mark_duplicates([a, b])], a["status"], a["duplicate_of"]
        (['a'], 'duplicate', 'b')
        >>> c = dict(b, frames=300)  # the same run folder, evaluated on another grid: not a duplicate
        >>> mark_duplicates([b, c])
        []
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for run in runs:
        if run.get("status") != "failed":
            groups.setdefault(tuple(run.get(k) for k in _IDENTITY), []).append(run)
    marked = []
    for group in groups.values():
        kept = max(group, key=_rank)  # max keeps the first of equals
        for run in group:
            # the same run folder evaluated on two grids (one job, two evaluate_grid calls) is one run
            if run is kept or _same_dir(run.get("run_dir"), kept.get("run_dir")):
                continue
            run["status"], run["duplicate_of"] = "duplicate", kept.get("run_dir")
            marked.append(run)
            warnings.warn(
                f"{run.get('run_dir')} ({run.get('frames')} frames, complete={run.get('complete')}) is the "
                f"same run config as {kept.get('run_dir')} ({kept.get('frames')} frames, "
                f"complete={kept.get('complete')}): it is marked duplicate and left out of the means, "
                "not pooled as another seed.",
                EvaluationWarning,
                stacklevel=2,
            )
    return marked


def dir_key(path: str | Path) -> str:
    """One spelling of a run or checkpoint folder: ``x/``, ``./x``, the absolute ``x`` and a link agree.

    Relative paths are read against the working directory, which ``run.py`` keeps (Hydra does not chdir).

    Examples:
        >>> dir_key("runs/a/") == dir_key("./runs/a")
        True
    """
    return str(Path(path).resolve())


def _same_dir(a: str | None, b: str | None) -> bool:
    return a is not None and b is not None and dir_key(a) == dir_key(b)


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
    A run's ``status`` defaults to ``ok`` (records made before it was written); a ``failed``
    run, which has no cells, gives one record with its ``error`` and no cell fields.
    """
    grid = read_grid(job_dir)
    if grid is None:
        return None
    return [rec for run in grid["runs"] for rec in _run_records(run)]


def _run_records(run: Mapping[str, Any]) -> list[dict[str, Any]]:
    info = {**run["run"], "status": run["run"].get("status", "ok")}
    if info["status"] == "failed":
        return [{**info, "episode_seeds": run.get("episode_seeds")}]
    return [{**info, **cell, "episode_seeds": run.get("episode_seeds")} for cell in run["rows"]]


def evaluation_records(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """:func:`grid_records` of every evaluation job of a sweep, in job order, each with its ``job`` name.

    The same experiment evaluated in two jobs (e.g. an interrupted run's early checkpoint
    and the finished run) is counted once: :func:`mark_duplicates` over the sweep's runs.
    """
    runs = []  # (job, the run's entry with its status), the run info shared by its cells' records
    for job in job_dirs(sweep_dir):
        grid = read_grid(job)
        for run in grid["runs"] if grid is not None else ():
            runs.append((job, {**run, "run": {**run["run"], "status": run["run"].get("status", "ok")}}))
    mark_duplicates([run["run"] for _, run in runs])
    return [{**rec, "job": job.name} for job, run in runs for rec in _run_records(run)]


def run_dirs_of(job_dir: str | Path) -> list[Path]:
    """The run folders of a training job: itself, or a seed-stacked job's ``seed-<s>/`` folders."""
    job_dir = Path(job_dir)
    seeds = sorted(p.parent for p in job_dir.glob("seed-*/config.yaml"))
    return seeds or [job_dir]


def training_records(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """Each training run's ``result.json``, ``run_dir`` set to its folder (runs without one skipped).

    A seed-stacked job (``seeds=[...]``) gives one record per seed, from its ``seed-<s>/`` folder,
    exactly as ``S`` single-seed jobs would.
    """
    return [
        {**result, "run_dir": str(run)}
        for job in job_dirs(sweep_dir)
        for run in run_dirs_of(job)
        if (result := read_result(run)) is not None
    ]


def evaluated_checkpoint(run_dir: str | Path) -> tuple[int, bool]:
    """``(frames, complete)`` of the checkpoint a run is evaluated at: its newest valid one.

    ``complete`` says the run finished (a complete ``result.json``). A finished run is only
    evaluated at the checkpoint it finished at: when its final checkpoint is damaged or gone,
    :class:`~torchrl_robust.trainers.checkpoint.CheckpointManager` falls back to an earlier
    one, whose policy is not the finished run's, so that is an error rather than a run
    reported as finished at fewer frames than its ``result.json`` says.

    Raises:
        FileNotFoundError: the run has no checkpoint.
        CheckpointError: its checkpoints are all damaged, or its ``result.json`` says it finished
            at other frames than its newest valid checkpoint's (the message names both).
    """
    run_dir = Path(run_dir)
    # from the files alone (no torch): an evaluation rerun that finds every run done stays cheap
    newest = newest_valid_checkpoint(run_dir / "checkpoints")
    if newest is None:
        raise FileNotFoundError(f"{run_dir} has no checkpoint to evaluate (checkpoints/ holds none).")
    frames, complete = checkpoint_frames(newest), run_complete(run_dir)
    # a result.json written before it held frames cannot be checked: such runs kept every checkpoint
    final = (read_result(run_dir) or {}).get("frames") if complete else None
    if final is not None and int(final) != frames:
        raise CheckpointError(
            f"{run_dir} finished at {int(final):,} frames (result.json), but its newest valid checkpoint, "
            f"{newest.name}, is at {frames:,}: the final checkpoint is damaged or missing (see the "
            "CheckpointWarning naming it), and an earlier checkpoint is not the finished run. Restore the "
            "run's checkpoints from a copy (a record made with python -m torchrl_robust.evaluation.record "
            "holds the final one); or, to evaluate the earlier checkpoint as an unfinished run, move "
            "result.json aside."
        )
    return frames, complete
