"""Robustness evaluation: parameter and action-perturbation grids, sweep summaries, plots, study reports."""

from torchrl_robust.evaluation.grid import (
    PERTURBATION_KINDS,
    Cell,
    evaluate_grid,
    load_run,
    parse_perturbation,
)
from torchrl_robust.evaluation.job import find_runs, run_grid_job
from torchrl_robust.evaluation.record import record_sweep
from torchrl_robust.evaluation.stats import mean_ci
from torchrl_robust.evaluation.summary import SummaryCallback, algo_label, collect_rows, write_summary

__all__ = [
    "PERTURBATION_KINDS",
    "Cell",
    "SummaryCallback",
    "algo_label",
    "collect_rows",
    "compare_across_seeds",
    "compare_paired",
    "evaluate_grid",
    "find_runs",
    "load_run",
    "mean_ci",
    "parse_perturbation",
    "record_sweep",
    "run_grid_job",
    "write_report",
    "write_summary",
]

_REPORT = ("compare_across_seeds", "compare_paired", "write_report")


def __getattr__(name: str):
    # lazy, so that ``python -m torchrl_robust.evaluation.report`` does not import the module twice
    if name in _REPORT:
        from torchrl_robust.evaluation import report

        return getattr(report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
