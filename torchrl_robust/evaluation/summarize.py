"""A sweep's summary and plots together: the Hydra callback and ``python -m torchrl_robust.evaluation``.

The top layer of :mod:`torchrl_robust.evaluation`: it calls the summary
(:func:`~torchrl_robust.evaluation.summary.write_summary`, which draws nothing) and hands
it the plots (:func:`~torchrl_robust.evaluation.plots.plot_summary`). Nothing in the package
imports this module except ``torchrl_robust.evaluation`` itself, so reading and
aggregation never depend on plotting.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from torchrl_robust._files import write_text_atomic
from torchrl_robust.evaluation.summary import write_summary
from torchrl_robust.evaluation.sweep import JOB_STATUS_FILE

__all__ = ["SummaryCallback", "main", "summarize_sweep"]


def summarize_sweep(sweep_dir: str | Path, *, plots: bool = True) -> dict[str, Any]:
    """Writes a sweep's ``summary.csv``, ``summary.json`` and (``plots``) its PNG plots; returns the JSON.

    Examples:
        >>> import tempfile
        >>> summarize_sweep(tempfile.mkdtemp())["jobs"]  # an empty sweep: nothing to plot
        0
    """
    if not plots:
        return write_summary(sweep_dir)
    # imported here: matplotlib is the optional ``plots`` extra
    from torchrl_robust.evaluation.plots import plot_summary

    return write_summary(sweep_dir, plots=plot_summary)


class SummaryCallback(Callback):
    """Hydra callback: keeps the sweep's summary current and draws the plots when a multirun ends.

    After every job (in the job's process) it records the job's status in
    ``job_status.json`` and rewrites the summary without plots, so a sweep whose
    multirun aborts on a failed job still has a summary listing it as failed; at
    the end of the multirun it rewrites the summary with plots, unless ``plots`` is false
    (``hydra.callbacks.summary.plots=false``: the tables only, e.g. for a sweep whose figures
    nobody reads, or without the ``plots`` extra; ``python -m torchrl_robust.evaluation``
    draws them later).

    Args:
        plots: draw the PNG plots when the multirun ends (default ``True``).
    """

    def __init__(self, plots: bool = True) -> None:
        self.plots = plots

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
        text = json.dumps(status)
        path = job_dir / JOB_STATUS_FILE
        if not path.exists() or path.read_text() != text:  # unchanged: the summary need not be rebuilt
            write_text_atomic(path, text)
        summarize_sweep(Path(config.hydra.sweep.dir), plots=False)

    def on_multirun_end(self, config, **kwargs) -> None:
        """Gathers every job folder of the sweep (failed jobs included)."""
        payload = summarize_sweep(Path(config.hydra.sweep.dir), plots=self.plots)
        print(
            f"[torchrl_robust] summary of {payload['jobs']} jobs ({len(payload['failed_jobs'])} failed): "
            f"{Path(config.hydra.sweep.dir) / 'summary.csv'}"
        )


def main(argv: list[str] | None = None) -> int:
    """CLI: rebuild ``summary.csv``, ``summary.json`` and plots of a sweep folder."""
    parser = argparse.ArgumentParser(
        description="Rebuild a sweep folder's summary.csv, summary.json and plots."
    )
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        parser.error(f"{args.sweep_dir} is not a folder")
    payload = summarize_sweep(args.sweep_dir, plots=not args.no_plots)
    print(json.dumps({k: payload[k] for k in ("jobs", "failed_jobs", "rows")}, indent=2))
    return 0
