"""The evaluation job ``run.py`` runs when ``checkpoint=`` is set: a grid over one or more runs.

Each run is evaluated on its own: one that cannot be (no checkpoint yet, a damaged
``state.pt``) becomes a ``failed`` entry with its error, and the others are still
evaluated and written; the job then ends with an :class:`EvaluationJobError` naming the
failed runs, so that ``run.py`` exits non-zero. Each run gets a ``status``
(:data:`~.sweep.RUN_STATUSES`): an unfinished run is ``unfinished`` (left out of means
unless ``grid.allow_incomplete``), and two copies of the same run config are never two
seeds (:func:`~.sweep.mark_duplicates`). The job's output folder is locked
(:class:`~torchrl_robust.trainers.lock.RunLock`) while it runs: a second job into the same
folder exits at once, naming the first one's pid.
"""

from __future__ import annotations

import csv
import json
import time
import warnings
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from torchrl_robust._files import write_text_atomic
from torchrl_robust.config import Config, validate_config
from torchrl_robust.evaluation.sweep import (
    GRID_FILE,
    RUN_CHECKS,
    EvaluationWarning,
    base_status,
    dir_key,
    evaluated_checkpoint,
    mark_duplicates,
    read_grid,
)
from torchrl_robust.trainers.checkpoint_files import CheckpointError
from torchrl_robust.trainers.lock import RunLock, RunLockedError

__all__ = ["GRID_COLUMNS", "PROGRESS_FILE", "EvaluationJobError", "find_runs", "run_grid_job"]

#: the runs a job has finished so far, rewritten after each: an interrupted job (a lost machine, the end of a
#: session) resumes from it; never read as the job's result, which is grid.json alone
PROGRESS_FILE = "grid.partial.json"

#: The columns of a job's ``grid.csv``, one row per run × cell.
GRID_COLUMNS = ["status", "algo", "alpha", "seed", "env", "complete", "frames", "mass", "friction", "kind",
                "level", "return_mean", "return_std", "ci_low", "ci_high", "episodes", *RUN_CHECKS, "run_dir",
                "error"]  # fmt: skip


class EvaluationJobError(RuntimeError):
    """Some runs of an evaluation job failed; ``grid.json`` and ``grid.csv`` were written with all of them.

    Attributes:
        payload: what :func:`run_grid_job` would have returned (every run, the failed ones
            with their ``error``).
        failed: the failed runs' info (``run_dir``, ``error``, ...).
    """

    def __init__(self, message: str, payload: dict[str, Any], failed: list[dict[str, Any]]) -> None:
        super().__init__(message)
        self.payload, self.failed = payload, failed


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
    request = {
        "masses": [float(m) for m in g.masses],
        "frictions": [float(f) for f in g.frictions],
        "perturbations": [str(p) for p in g.perturbations],
        "episodes": int(g.episodes),
        "seed": int(g.seed),
        "scale_inertia": bool(g.scale_inertia),
    }
    if g.judge is None:  # no key: a grid.json written before judges existed still answers the request
        return request
    # checked once here rather than failing every run of the job; the judge's checkpoint is part of
    # the request, so a judge trained further (or again) is never answered by the old results
    judge = Path(g.judge)
    state, why = None, "no config.yaml"
    if (judge / "config.yaml").exists():
        try:
            state, why = evaluated_checkpoint(judge), "no complete result.json"
        except (FileNotFoundError, CheckpointError) as err:
            why = str(err)
    if state is None or not state[1]:
        raise ValueError(
            f"grid.judge={str(judge)!r} is not a finished run with a checkpoint (config.yaml, checkpoints/ "
            f"and a complete result.json; here: {why}): a judge must be a fixed, finished critic."
        )
    return {**request, "judge": str(judge), "judge_frames": state[0]}


def _checkpoint_state(run_dir: Path) -> tuple[int, bool] | None:
    """``(frames, complete)`` of the checkpoint a run would be evaluated at; ``None`` if it cannot be.

    ``None`` also for a finished run whose final checkpoint is damaged
    (:func:`~.grid.evaluated_checkpoint`): its earlier results are not reused, and evaluating
    it again makes it a ``failed`` entry.
    """
    try:
        return evaluated_checkpoint(run_dir)
    except (FileNotFoundError, CheckpointError):
        return None


def _reusable(out_dir: Path, checkpoint: str, request: dict) -> dict[str, tuple[dict, bool]]:
    """Absolute ``run_dir`` → (its entry in the earlier files, whether from ``grid.json``), same request.

    Failed entries and those written before the per-run checks are not reused. The progress
    file is read after ``grid.json``, so where both hold a run its newer entry is kept.
    """
    reusable: dict[str, tuple[dict, bool]] = {}
    for payload, final in ((read_grid(out_dir), True), (_read_progress(out_dir), False)):
        if payload is None or payload.get("grid") != request:
            continue
        if dir_key(str(payload.get("checkpoint"))) != dir_key(checkpoint):
            continue
        reusable.update(
            (dir_key(r["run"]["run_dir"]), (r, final))
            for r in payload["runs"]
            if r["run"].get("status") != "failed" and "attack_drop" in r["run"]
        )
    return reusable


def evaluate_grid(run_dir: Path, **grid: Any) -> dict[str, Any]:
    """:func:`~torchrl_robust.evaluation.grid.evaluate_grid`, imported on first use.

    torch, TorchRL and the envs are imported only for a run to evaluate: a rerun that finds every
    run done reads files only.
    """
    from torchrl_robust.evaluation.grid import evaluate_grid as evaluate

    return evaluate(run_dir, **grid)


def _read_progress(out_dir: Path) -> dict[str, Any] | None:
    try:
        return json.loads((out_dir / PROGRESS_FILE).read_text())
    except (FileNotFoundError, json.JSONDecodeError):  # none, or a file torn by a kill: evaluate again
        return None


def _write_atomic(path: Path, payload: dict[str, Any]) -> None:
    write_text_atomic(path, json.dumps(payload, indent=1, default=float))


def _failed(run_dir: Path, err: Exception, seconds: float) -> dict[str, Any]:
    """A failed run's entry: what its ``config.yaml`` says it is, if it can be read, and the error."""
    run: dict[str, Any] = {"run_dir": str(run_dir)}
    try:
        saved = OmegaConf.load(run_dir / "config.yaml")
        run.update(algo=saved.algo.name, alpha=float(saved.alpha), seed=int(saved.seed), env=saved.env.name)
    except Exception:  # the run is already failed: name what can be named
        pass
    error = f"{type(err).__name__}: {err}"
    warnings.warn(
        f"{run_dir} was not evaluated ({error}); the other runs are.", EvaluationWarning, stacklevel=3
    )
    return {"run": {**run, "status": "failed", "error": error}, "rows": [], "wall_time_s": seconds}


def _write_csv(path: Path, runs: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=GRID_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for run in runs:
            for row in run["rows"] or [{}]:  # a failed run: one row with its status and error
                writer.writerow({**run["run"], **row})


def _lock(out_dir: Path) -> RunLock:
    """The job folder's lock, taken; a folder another live job holds is an error naming that job."""
    lock = RunLock(out_dir)
    try:
        return lock.acquire()
    except RunLockedError:
        info = lock.holder()
        pid, host = info.get("pid", "?"), info.get("host", "?")
        command = f" ({' '.join(map(str, info['argv']))})" if info.get("argv") else ""
        raise RunLockedError(
            f"{out_dir} is in use by another evaluation job, pid {pid} on host {host}, started "
            f"{info.get('started', '?')}{command}: two jobs writing one folder would overwrite each "
            f"other's grid.json. Wait for it to finish (rerunning then reuses its results) or stop it "
            f"(kill {pid} on {host}), or give this job another folder (hydra.run.dir=..., or "
            "hydra.sweep.dir=... for a multirun)."
        ) from None


def run_grid_job(cfg: Config, out_dir: str | Path) -> dict[str, Any]:
    """Evaluates every run under ``cfg.checkpoint`` on ``cfg.grid``; writes ``grid.json`` and ``grid.csv``.

    A run that cannot be evaluated is a ``failed`` entry (``error`` says why) and the
    others are evaluated. Every entry has a ``status``: ``ok``, ``unfinished`` (the run
    did not finish and ``grid.allow_incomplete`` is false), ``duplicate`` (the same run
    config as another run of the job, which is kept: see :func:`~.sweep.mark_duplicates`)
    or ``failed``. Where some run failed, the job ends with :class:`EvaluationJobError`
    once both files are written (so ``run.py`` exits non-zero, and a multirun lists the
    job as failed); its ``payload`` is what would have been returned.

    ``out_dir`` is locked while the job runs (``run.lock``, the training runs' lock):
    a second job into the same folder raises
    :class:`~torchrl_robust.trainers.lock.RunLockedError` naming the first one's pid before
    it reads or writes anything there. A multirun's jobs each write their own job folder, so
    they never wait on each other.

    With ``cfg.resume`` (the default), a run whose entry in the job folder's earlier
    ``grid.json`` answers the same grid on the same checkpoint (same frames, same
    completeness) is not evaluated again, and a job with nothing new is not rewritten
    (``reused`` in the returned payload; ``reused_runs`` counts the runs taken from earlier
    files and ``evaluated_s`` times the others): rerunning an interrupted evaluation sweep into
    the same ``hydra.sweep.dir`` only does what did not finish, failed runs included.
    Within a job, each evaluated run is saved at once to :data:`PROGRESS_FILE`, so a job
    killed on its sixth run resumes at its sixth; ``grid.json``, written last, replaces it.

    Raises:
        EvaluationJobError: some run failed (after ``grid.json`` and ``grid.csv`` are written).
        RunLockedError: another live job holds ``out_dir``.
    """
    validate_config(cfg)  # a bad grid fails once, here, not once per run
    out_dir = Path(out_dir)
    lock = _lock(out_dir)  # creates the folder
    try:
        payload = _run_grid_job(cfg, out_dir)
    finally:
        lock.release()
    failed = [r["run"] for r in payload["runs"] if r["run"]["status"] == "failed"]
    if failed:
        # the same rule as a job that crashes: the command fails, and the files hold everything
        raise EvaluationJobError(
            f"{len(failed)} of {len(payload['runs'])} run(s) under checkpoint={cfg.checkpoint} could not be "
            f"evaluated; {out_dir / GRID_FILE} and grid.csv hold every run, these with their error: "
            + "; ".join(f"{r['run_dir']}: {str(r.get('error')).rstrip('.')}" for r in failed)
            + ". Fix them and rerun the same command: the runs evaluated are reused.",
            payload,
            failed,
        )
    return payload


def _run_grid_job(cfg: Config, out_dir: Path) -> dict[str, Any]:
    """:func:`run_grid_job` in its locked folder: evaluates, writes, returns the payload."""
    g = cfg.grid
    request = _grid_request(cfg)
    run_dirs = find_runs(cfg.checkpoint)
    if not cfg.resume:  # redo everything: an interrupted redo must not resume from the old results either
        (out_dir / PROGRESS_FILE).unlink(missing_ok=True)
    earlier = _reusable(out_dir, str(cfg.checkpoint), request) if cfg.resume else {}
    runs, reused, unchanged, evaluated_s = [], 0, True, 0.0
    for run_dir in run_dirs:
        entry, final = earlier.get(dir_key(run_dir), (None, False))
        if entry is not None and _checkpoint_state(run_dir) == (
            entry["run"]["frames"],
            entry["run"]["complete"],
        ):
            runs.append(entry)
            reused += 1
            unchanged &= final  # a run from the progress file is not in grid.json yet
            continue
        unchanged = False
        started = time.perf_counter()
        try:
            entry = evaluate_grid(
                run_dir,
                masses=g.masses,
                frictions=g.frictions,
                perturbations=g.perturbations,
                episodes=g.episodes,
                seed=g.seed,
                workers=g.workers,
                scale_inertia=g.scale_inertia,
                judge=g.judge,
            )
        except Exception as err:  # one bad run must not discard the others' results
            entry = _failed(run_dir, err, time.perf_counter() - started)
        evaluated_s += time.perf_counter() - started
        runs.append(entry)
        progress = {"checkpoint": str(cfg.checkpoint), "grid": request, "runs": runs}
        _write_atomic(out_dir / PROGRESS_FILE, progress)
    before = [(r["run"].get("status"), r["run"].get("duplicate_of")) for r in runs]
    for run in runs:  # statuses from scratch: allow_incomplete, or the set of runs, may have changed
        run["run"].pop("duplicate_of", None)
        run["run"]["status"] = base_status(run["run"], g.allow_incomplete)
    mark_duplicates([r["run"] for r in runs])
    payload = {
        "checkpoint": str(cfg.checkpoint),
        "grid": request,
        "allow_incomplete": bool(g.allow_incomplete),
        "runs": runs,
    }
    after = [(r["run"]["status"], r["run"].get("duplicate_of")) for r in runs]
    counts = {"reused_runs": reused, "evaluated_s": evaluated_s}
    written = (out_dir / GRID_FILE).exists() and (out_dir / "grid.csv").exists()
    if unchanged and before == after and written:  # grid.json already says all of it: leave it be
        (out_dir / PROGRESS_FILE).unlink(missing_ok=True)
        return {**payload, "reused": True, **counts}
    _write_csv(out_dir / "grid.csv", runs)
    _write_atomic(out_dir / GRID_FILE, payload)  # last: its presence marks the job as done
    (out_dir / PROGRESS_FILE).unlink(missing_ok=True)  # after: a kill in between loses nothing
    return {**payload, **counts}
