"""Metric sinks: a tidy ``metrics.csv`` in the run directory, and wandb (offline by default)."""

from __future__ import annotations

import csv
import logging
import os
import uuid
from pathlib import Path
from typing import Any

__all__ = ["MetricsLogger", "wandb_grouping"]

log = logging.getLogger("torchrl_robust")


def wandb_grouping(cfg) -> dict[str, Any]:
    """A run's wandb ``group`` (one setting, all its seeds) and ``tags`` (algorithm, env, α, sweep).

    Examples:
        >>> from torchrl_robust.config import compose_config
        >>> wandb_grouping(compose_config(["algo=ear_ddpg", "seed=3"]))
        {'group': 'ear_ddpg-Hopper-v4-a0.1', 'tags': ['ear_ddpg', 'Hopper-v4', 'alpha=0.1']}
    """
    tags = [cfg.algo.name, cfg.env.name, f"alpha={cfg.alpha}"]
    if cfg.seeds:
        tags.append("seed-stacked")
    return {"group": f"{cfg.algo.name}-{cfg.env.name}-a{cfg.alpha}", "tags": tags}


_HEADER = ["step", "key", "value"]


def _whole_row(row: list[str]) -> bool:
    """Whether a metrics.csv row is complete: an integer step, a key and a number."""
    if len(row) != 3 or not row[0].isdigit() or not row[1]:
        return False
    try:
        float(row[2])
    except ValueError:
        return False
    return True


class MetricsLogger:
    """Writes one row per ``log(step, metrics)``: ``metrics.csv`` (long format) and wandb.

    ``metrics.csv`` has the columns ``step, key, value`` so rows with different
    keys (training vs evaluation) live in one file and append cleanly after a
    resume. Rows after the resumed frame are dropped first, so a resumed run
    never holds two rows for one step.

    Args:
        run_dir: the run directory.
        backend: ``"wandb"`` (CSV + wandb), ``"csv"`` or ``"none"`` (nothing).
        config: the resolved config, stored with the wandb run.
        project: wandb project name.
        mode: wandb mode; ``None`` takes ``WANDB_MODE`` or falls back to ``"offline"``.
        resume_step: the frame count the run (re)starts from: rows after it, left by an
            interrupted attempt, are dropped (``0`` drops them all; ``None`` keeps the file).
        name: the wandb run's display name.
        concurrent: other loggers of this process stay open meanwhile (one wandb run each).
        group: the wandb group (runs of one setting across seeds: ``<algo>-<env>-a<alpha>``).
        tags: wandb tags (algorithm, env, ...), for filtering in the UI.

    An offline wandb run logs, once, how to upload it: each launch of a run (a resume
    too) writes its own ``wandb/offline-run-*`` folder under the same run id, and
    ``wandb sync --id <id> <run dir>/wandb/offline-run-*`` uploads them into one run, in
    order of their start time.
    """

    def __init__(
        self,
        run_dir: str | os.PathLike,
        backend: str = "csv",
        *,
        config: dict[str, Any] | None = None,
        project: str = "torchrl_robust",
        mode: str | None = None,
        resume_step: int | None = None,
        name: str | None = None,
        concurrent: bool = False,
        group: str | None = None,
        tags: list[str] | None = None,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.backend = backend
        self.path = self.run_dir / "metrics.csv"
        self._wandb = None
        if backend == "none":
            return
        if resume_step is not None and self.path.exists():
            self._truncate(resume_step)
        if not self.path.exists():
            # the header lands whole or not at all: a kill between creating the file and writing its
            # first line left an empty metrics.csv, which no resume could read
            self._rewrite([_HEADER])
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file)
        if backend == "wandb":
            import wandb

            mode = mode or os.environ.get("WANDB_MODE") or "offline"
            self._wandb = wandb.init(
                project=project,
                dir=str(self.run_dir),
                config=config,
                mode=mode,
                name=name,
                id=self._wandb_id(),
                resume="allow",
                # several runs open at once in one process (a seed-stacked job: one per seed)
                reinit="create_new" if concurrent else "default",
                group=group,
                tags=tags,
                settings=wandb.Settings(silent=True),
            )
            if mode == "offline":
                log.info(
                    "wandb: offline run %s in %s; upload it later with: wandb sync --id %s %s",
                    self._wandb.id, self.run_dir / "wandb", self._wandb.id,
                    self.run_dir / "wandb" / "offline-run-*",
                )  # fmt: skip

    def _wandb_id(self) -> str:
        # One wandb run per run directory, also across resumes.
        path = self.run_dir / ".wandb_id"
        if not path.exists():
            path.write_text(uuid.uuid4().hex[:12])
        return path.read_text().strip()

    def _truncate(self, step: int) -> None:
        """Keeps the rows up to ``step`` (the checkpoint a resume starts from), whole rows only.

        A kill can leave the file empty, or its last row torn mid-write (``250,train/lo``,
        or ``250,train/loss_value,0.1`` of ``0.125``): such a row is dropped (a row is whole
        when its line ended), never read as a header or a number.
        """
        text = self.path.read_text()
        lines = text.splitlines(keepends=True)
        if lines and not lines[-1].endswith("\n"):
            lines.pop()  # torn mid-write: even a whole-looking number may have lost digits
        rows = list(csv.reader(lines))
        if rows and rows[0] == _HEADER:
            rows = rows[1:]
        self._rewrite([_HEADER, *(r for r in rows if _whole_row(r) and int(r[0]) <= step)])

    def _rewrite(self, rows: list[list[str]]) -> None:
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(rows)
        os.replace(tmp, self.path)

    def log(self, step: int, metrics: dict[str, float]) -> None:
        """Records ``metrics`` at frame ``step``."""
        if self.backend == "none" or not metrics:
            return
        for key, value in metrics.items():
            self._writer.writerow([step, key, f"{float(value):.6g}"])
        self._file.flush()
        if self._wandb is not None:
            self._wandb.log(dict(metrics), step=step)

    def close(self) -> None:
        """Flushes and closes the sinks."""
        if self.backend == "none":
            return
        self._file.close()
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None
