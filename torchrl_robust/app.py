"""What ``run.py`` does around Hydra: early checks, one-line errors in CLI terms, no stray folders.

Hydra makes the run folder (``.hydra/``, ``run.log``) before the task function starts, so
a bad value found there would leave a folder behind. Two layers keep the promise that a
bad command writes nothing:

- :func:`check_command_line` runs before Hydra, on the raw arguments: a config-group
  choice with no file (``env=Hopper-v6``), and values that become folder names
  (``env.name``, ``algo.name``) that are not plain ids;
- :func:`validated` runs first in the task function: the whole typed config is checked
  (:func:`~torchrl_robust.config.validate_config`), and on an error the folder Hydra has
  just made is removed again (only if it holds nothing but Hydra's own files).

Errors are printed as one ``run.py: error: ...`` line (exit code 2), not a traceback.
"""

from __future__ import annotations

import re
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from torchrl_robust.config import Config, to_config, validate_config

__all__ = [
    "PATH_KEYS",
    "UsageError",
    "check_command_line",
    "describe",
    "exit_on_usage_error",
    "remove_fresh_run_dir",
    "validated",
]


#: config keys whose values become parts of the run folder's path (conf/config.yaml's hydra.run.dir)
PATH_KEYS = ("env.name", "algo.name")
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:/-]*")  # gymnasium ids may hold a namespace: "ns/Name-v0"
# what Hydra itself writes into a job folder before the task function runs
_HYDRA_FILES = {".hydra", "run.log"}


class UsageError(ValueError):
    """A bad command line or config value, reported as one line naming the key and the fix."""


def _overrides(argv: Sequence[str]) -> list[tuple[str, str]]:
    out = []
    for arg in argv:
        if arg.startswith("-") or "=" not in arg:
            continue  # flags (-m, --help) and bare words are Hydra's
        key, _, value = arg.partition("=")
        out.append((key.lstrip("+~"), value))
    return out


def check_command_line(argv: Sequence[str], conf_dir: str | Path) -> None:
    """Rejects, before Hydra runs, what would otherwise fail late or in Hydra's words.

    Raises:
        UsageError: ``env=<name>`` with no ``conf/env/<name>.yaml`` (the message points to
            ``env.name=``), or an ``env.name`` / ``algo.name`` value that is not a plain id.

    Examples:
        >>> check_command_line(["algo=ear_ddpg", "env=Hopper-v4", "alpha=0.1"], "conf")
        >>> check_command_line(["algo.name=../../escape"], "conf")
        Traceback (most recent call last):
            ...
        torchrl_robust.app.UsageError: algo.name='../../escape' is not a plain id ...
    """
    conf_dir = Path(conf_dir)
    for key, value in _overrides(argv):
        for choice in value.split(","):  # a multirun sweep: a,b,c
            choice = choice.strip()
            if key in PATH_KEYS and choice and not (_ID.fullmatch(choice) and ".." not in choice):
                raise UsageError(
                    f"{key}={choice!r} is not a plain id (letters, digits and _ . : - /, no '..'): "
                    "it names the run folder, so it may not leave outputs/ (e.g. env.name=Hopper-v4)."
                )
            group = conf_dir / "env"
            if key == "env" and group.is_dir() and not (group / f"{choice}.yaml").exists():
                shipped = sorted(p.stem for p in group.glob("*.yaml"))
                raise UsageError(
                    f"env={choice} has no config (conf/env/{choice}.yaml); shipped: {', '.join(shipped)}. "
                    f"For any other gymnasium id use env.name={choice} (it keeps the schema's defaults, "
                    "e.g. env.reward_scale=0.01: set what your env needs)."
                )


def remove_fresh_run_dir(run_dir: str | Path, stop_at: str | Path | None = None) -> bool:
    """Removes ``run_dir`` if it holds only what Hydra wrote into it; then its empty parents.

    A folder holding anything else (a run's ``config.yaml``, checkpoints, results) is left
    untouched. Parents are removed while empty, up to (not including) ``stop_at`` (default:
    the current directory). Returns whether ``run_dir`` was removed.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir() or {p.name for p in run_dir.iterdir()} - _HYDRA_FILES:
        return False
    shutil.rmtree(run_dir)
    stop = Path(stop_at or Path.cwd()).resolve()
    parent = run_dir.resolve().parent
    # a multirun's folder holding only Hydra's multirun.yaml goes too
    only_hydra = {"multirun.yaml"}
    while parent != stop and stop in parent.parents and {q.name for q in parent.iterdir()} <= only_hydra:
        shutil.rmtree(parent)
        parent = parent.parent
    return True


def validated(cfg: DictConfig, run_dir: str | Path) -> Config:
    """The typed, validated config; on a bad value, the fresh run folder is removed and the error raised.

    Raises:
        UsageError: naming the key (the original error chained).
    """
    try:
        config = to_config(cfg)
        validate_config(config)
    except (ValueError, TypeError) as err:
        remove_fresh_run_dir(run_dir)
        raise UsageError(str(err)) from err
    return config


def describe(result: dict, started_at: float) -> str:
    """One run's closing line, rounded: ``complete: EAR-DDPG ... eval return 1023.4 ...``.

    A run whose ``result.json`` predates this launch (``started_at``) was not trained again:
    it says ``already complete``.

    Examples:
        >>> r = {"status": "complete", "algo": "ddpg", "env": "Hopper-v4", "seed": 0, "frames": 2000,
        ...      "final_eval_return": 123.456, "final_q_bias_ratio": 1.234, "sec_per_1k_steps": 7.891,
        ...      "finished_at": 10.0}
        >>> describe(r, started_at=20.0)[:60]
        'already complete: ddpg on Hopper-v4, seed 0, 2,000 frames, e'
        >>> describe(r, started_at=0.0)[-47:]
        'eval return 123.5, Q/MC 1.23, 7.89 s / 1k steps'
    """

    def num(value, fmt: str) -> str:
        return "n/a" if value is None else format(value, fmt)

    status = result["status"]
    if status == "complete" and result.get("finished_at", started_at) < started_at:
        status = "already complete"
    return (
        f"{status}: {result['algo']} on {result['env']}, seed {result['seed']}, {result['frames']:,} frames, "
        f"eval return {num(result.get('final_eval_return'), '.1f')}, "
        f"Q/MC {num(result.get('final_q_bias_ratio'), '.2f')}, "
        f"{num(result.get('sec_per_1k_steps'), '.2f')} s / 1k steps"
    )


def exit_on_usage_error(err: UsageError) -> None:
    """Prints ``run.py: error: <message>`` on stderr and exits with code 2 (argparse's convention)."""
    print(f"run.py: error: {err}", file=sys.stderr)
    raise SystemExit(2)
