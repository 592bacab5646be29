"""A study's durable record: its sweeps' small files, without the replay buffers, kept in git.

``python -m torchrl_robust.evaluation.record --train <sweep> [--sweep NAME=<sweep> ...] --out <dir>``

A training run's folder is mostly its replay buffer (88 MB for a 300k-frame Hopper run);
the rest is a few hundred kB. The record keeps that rest, in the sweeps' own layout
(``<out>/train/<job>/``, ``<out>/<name>/<job>/``), so that everything that reads a sweep
(:func:`~torchrl_robust.evaluation.write_summary`, the report, ``checkpoint=`` evaluation)
reads a record too, on a machine that never trained the runs:

- a finished training job: ``.hydra/overrides.yaml``, ``config.yaml``, ``result.json``,
  ``metrics.csv`` and a slim last checkpoint (actor, critic, adversary, observation
  normaliser, run state: what evaluation needs; no optimisers, target networks or buffer),
  so ``python run.py -m +sweep=mass_friction checkpoint=<out>/train`` re-evaluates it;
- an evaluation job: ``.hydra/overrides.yaml``, ``grid.json``, ``grid.csv``.

Recording is additive: jobs already in the record and absent from the sweeps stay, a
job present in both is replaced by the sweep's (it is newer), and an unfinished training
run is not recorded.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

from torchrl_robust.evaluation.sweep import GRID_FILE, RESULT_FILE, job_dirs
from torchrl_robust.trainers.checkpoint import CheckpointManager, run_complete

__all__ = ["EVAL_FILES", "SLIM_STATE_KEYS", "TRAIN_FILES", "main", "record_sweep"]

TRAIN_FILES = (".hydra/overrides.yaml", "config.yaml", RESULT_FILE, "metrics.csv")
EVAL_FILES = (".hydra/overrides.yaml", GRID_FILE, "grid.csv")
# what load_run and the adversary's evaluation read from a checkpoint
SLIM_STATE_KEYS = ("run_state", "actor", "critic", "adversary", "obs_norm", "config")


def _replace_dir(tmp: Path, final: Path) -> None:
    """Swaps ``tmp`` in for ``final``: the old folder is only removed once the new one is complete."""
    old = final.with_name(f".{final.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def _record_job(job: Path, dest: Path, training: bool) -> None:
    tmp = dest.with_name(f".{dest.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    for name in TRAIN_FILES if training else EVAL_FILES:
        if (job / name).exists():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(job / name, tmp / name)
    if training:
        loaded = CheckpointManager(job / "checkpoints").load()
        if loaded is None:
            raise FileNotFoundError(f"{job} is marked complete but has no checkpoint to record.")
        state, path = loaded
        slim = {k: state[k] for k in SLIM_STATE_KEYS if k in state}
        # through the manager: a manifest, so the slim checkpoint is verified when loaded
        frames = state["run_state"]["frames"]
        CheckpointManager(tmp / "checkpoints", keep=1).save(slim, frames, name=path.name)
    _replace_dir(tmp, dest)


def record_sweep(sweep_dir: str | Path, out_dir: str | Path, *, training: bool) -> list[str]:
    """Copies a sweep's finished jobs into ``out_dir`` (one folder per job); returns their names.

    Args:
        sweep_dir: a Hydra sweep folder (jobs with ``.hydra/overrides.yaml``).
        out_dir: the record's folder for this sweep, e.g. ``docs/results/hopper-v4/record/train``.
        training: a training sweep (finished runs, slim checkpoints) or an evaluation sweep
            (jobs with a ``grid.json``).

    Examples:
        >>> import tempfile
        >>> record_sweep(tempfile.mkdtemp(), tempfile.mkdtemp(), training=False)  # nothing finished
        []
    """
    out = Path(out_dir)
    recorded = []
    for job in job_dirs(sweep_dir):
        done = run_complete(job) if training else (job / GRID_FILE).exists()
        if not done:
            continue
        out.mkdir(parents=True, exist_ok=True)
        _record_job(job, out / job.name, training)
        recorded.append(job.name)
    return recorded


def main(argv: list[str] | None = None) -> int:
    """CLI: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=Path, required=True, help="the training sweep folder")
    parser.add_argument(
        "--sweep",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="an evaluation sweep, recorded under <out>/NAME (repeatable)",
    )
    parser.add_argument("--out", type=Path, required=True, help="the record folder")
    args = parser.parse_args(argv)
    sweeps = {"train": (args.train, True)}
    for item in args.sweep:
        name, sep, path = item.partition("=")
        if not sep or not name or name == "train":
            parser.error(f"--sweep {item!r}: expected NAME=DIR with a NAME other than 'train'")
        sweeps[name] = (Path(path), False)
    for name, (path, _) in sweeps.items():
        if not path.is_dir():
            parser.error(f"the {name} sweep {path} is not a folder")
    for name, (path, training) in sweeps.items():
        jobs = record_sweep(path, args.out / name, training=training)
        print(f"[torchrl_robust] recorded {len(jobs)} {name} job(s) -> {args.out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
