"""A study's durable record: its sweeps' small files, without the replay buffers, kept in git.

``python -m torchrl_robust.evaluation.record [--train <sweep>] [--sweep NAME=<sweep> ...] --out <dir>``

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

A seed-stacked training job (``seeds=[...]``, one ``seed-<s>/`` run folder per seed) is
recorded seed by seed: ``<out>/train/<job>/seed-<s>/`` holds what a single run's record
holds, with its own ``.hydra/overrides.yaml`` (the job's overrides with ``seed=<s>`` for
``seeds=[...]``: the command of the equivalent single run), and the job folder's
``.hydra/overrides.yaml`` holds the overrides its seeds share. So jobs of one setting
trained in different sessions (seeds 0-3, then 4-7) add their seeds to one folder; one
whose shared overrides differ from those already recorded there is refused, never mixed in.

Recording is additive: jobs already in the record and absent from the sweeps stay, a
job present in both is replaced by the sweep's (it is newer), and an unfinished training
run is not recorded. An evaluation job whose ``grid.json`` is the recorded one, byte for
byte, is left as recorded: rerun in a later session with other overrides (``grid.workers``)
and nothing new to evaluate, it would otherwise replace the record's ``.hydra/`` with an
invocation that computed none of its numbers.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

import yaml

from torchrl_robust.evaluation.sweep import GRID_FILE, RESULT_FILE, job_dirs, read_result, run_dirs_of
from torchrl_robust.trainers.checkpoint_files import CheckpointError, run_complete

__all__ = ["EVAL_FILES", "SLIM_STATE_KEYS", "TRAIN_FILES", "main", "record_sweep"]

#: A training run's small files a record keeps (no checkpoint: that is slimmed apart).
TRAIN_FILES = (".hydra/overrides.yaml", "config.yaml", RESULT_FILE, "metrics.csv")
#: An evaluation job's files a record keeps.
EVAL_FILES = (".hydra/overrides.yaml", GRID_FILE, "grid.csv")
#: what load_run and the adversary's evaluation read from a checkpoint
SLIM_STATE_KEYS = ("run_state", "actor", "critic", "adversary", "obs_norm", "config")


def _replace_dir(tmp: Path, final: Path) -> None:
    """Swaps ``tmp`` in for ``final``: the old folder is only removed once the new one is complete."""
    old = final.with_name(f".{final.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def _write_overrides(path: Path, overrides: list[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(overrides, default_flow_style=False, sort_keys=False))


def _record_job(job: Path, dest: Path, training: bool, overrides: list[str] | None = None) -> None:
    """Copies one job (or one seed's run folder, with ``overrides`` as its own) into ``dest``."""
    loaded = None
    if training:  # checked before anything is written: a refused run leaves no temporary folder
        # torch only here: recording an evaluation sweep copies files
        from torchrl_robust.trainers.checkpoint import CheckpointManager

        loaded = CheckpointManager(job / "checkpoints").load()
        if loaded is None:
            raise FileNotFoundError(f"{job} is marked complete but has no checkpoint to record.")
        frames, final = loaded[0]["run_state"]["frames"], (read_result(job) or {}).get("frames")
        if final is not None and int(final) != int(frames):  # an earlier checkpoint is not the finished run
            raise CheckpointError(
                f"{job} finished at {int(final):,} frames (result.json), but its newest valid checkpoint, "
                f"{loaded[1].name}, is at {int(frames):,}: the final checkpoint is damaged or missing. "
                "Restore it from a copy before recording the run."
            )
    tmp = dest.with_name(f".{dest.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    for name in TRAIN_FILES if training else EVAL_FILES:
        if (job / name).exists():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(job / name, tmp / name)
    if overrides is not None:
        _write_overrides(tmp / ".hydra" / "overrides.yaml", overrides)
    if loaded is not None:
        state, path = loaded
        slim = {k: state[k] for k in SLIM_STATE_KEYS if k in state}
        # through the manager: a manifest, so the slim checkpoint is verified when loaded
        frames = state["run_state"]["frames"]
        CheckpointManager(tmp / "checkpoints", keep=1).save(slim, frames, name=path.name)
    _replace_dir(tmp, dest)


def _same_grid(job: Path, dest: Path) -> bool:
    # a job rerun only to add runs rewrites its .hydra/ even where it evaluated nothing new (every run
    # resumed): its grid.json is then left byte for byte as it was, and the record keeps the .hydra/ of
    # the invocation that made those numbers
    recorded = dest / GRID_FILE
    return recorded.is_file() and recorded.read_bytes() == (job / GRID_FILE).read_bytes()


def _shared_overrides(job: Path) -> list[str]:
    """A seed-stacked job's overrides without its ``seeds=`` item: what its seeds have in common."""
    overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text()) or []
    return [o for o in overrides if o.split("=", 1)[0].lstrip("+~") != "seeds"]


def _record_seed_job(job: Path, dest: Path) -> list[str]:
    """Records a seed-stacked job's finished seeds into ``dest`` (beside seeds recorded earlier)."""
    shared = _shared_overrides(job)
    marker = dest / ".hydra" / "overrides.yaml"
    if marker.exists():
        recorded = yaml.safe_load(marker.read_text()) or []
        if sorted(recorded) != sorted(shared):
            raise ValueError(
                f"{job} and the seeds already recorded in {dest} are different settings: shared overrides "
                f"{sorted(shared)} vs {sorted(recorded)}. Record it under another name (another "
                "hydra.run.dir) or into another --out."
            )
    names = []
    for run in run_dirs_of(job):
        if run_complete(run):
            seed = yaml.safe_load((run / "config.yaml").read_text())["seed"]
            dest.mkdir(parents=True, exist_ok=True)
            _record_job(run, dest / run.name, training=True, overrides=[*shared, f"seed={seed}"])
            names.append(f"{job.name}/{run.name}")
    if names:
        _write_overrides(marker, shared)
    return names


def record_sweep(sweep_dir: str | Path, out_dir: str | Path, *, training: bool) -> list[str]:
    """Copies a sweep's finished jobs into ``out_dir`` (one folder per job); returns their names.

    Args:
        sweep_dir: a Hydra sweep folder (jobs with ``.hydra/overrides.yaml``).
        out_dir: the record's folder for this sweep, e.g. ``docs/results/hopper-v4/record/train``.
        training: a training sweep (finished runs, slim checkpoints) or an evaluation sweep
            (jobs with a ``grid.json``).

    Returns:
        The recorded jobs' folder names; ``<job>/seed-<s>`` for each seed of a seed-stacked job.
        An evaluation job whose ``grid.json`` equals the recorded one is left as it is and not named.

    Raises:
        ValueError: a seed-stacked job's shared overrides differ from those of the seeds already
            recorded under its name in ``out_dir``.

    Examples:
        >>> import tempfile
        >>> record_sweep(tempfile.mkdtemp(), tempfile.mkdtemp(), training=False)  # nothing finished
        []
    """
    out = Path(out_dir)
    recorded = []
    for job in job_dirs(sweep_dir):
        stacked = training and run_dirs_of(job) != [job]
        dest = out / job.name
        if training and dest.exists() and (run_dirs_of(dest) != [dest]) != stacked:
            # replacing one with the other would drop the recorded seeds (or the recorded run)
            kinds = (
                ("a seed-stacked job", "a single run") if stacked else ("a single run", "seed-stacked seeds")
            )
            raise ValueError(
                f"{job} is {kinds[0]}, but {dest} already records {kinds[1]} under that name: record it "
                "under another name (another hydra.run.dir) or into another --out."
            )
        if stacked:
            recorded += _record_seed_job(job, dest)
            continue
        done = run_complete(job) if training else (job / GRID_FILE).exists()
        if not done or (not training and _same_grid(job, dest)):
            continue
        out.mkdir(parents=True, exist_ok=True)
        _record_job(job, out / job.name, training)
        recorded.append(job.name)
    return recorded


def main(argv: list[str] | None = None) -> int:
    """CLI: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=Path, help="the training sweep folder (recorded under <out>/train)")
    parser.add_argument(
        "--sweep",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="an evaluation sweep, recorded under <out>/NAME (repeatable)",
    )
    parser.add_argument("--out", type=Path, required=True, help="the record folder")
    args = parser.parse_args(argv)
    if args.train is None and not args.sweep:
        parser.error("nothing to record: give --train and/or --sweep NAME=DIR")
    # evaluation sweeps can be recorded after their training runs were (from another session)
    sweeps = {} if args.train is None else {"train": (args.train, True)}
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
