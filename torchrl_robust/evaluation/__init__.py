"""Robustness evaluation: parameter and action-perturbation grids, sweep summaries, plots, study reports."""

from torchrl_robust.evaluation.grid import (
    PERTURBATION_KINDS,
    Cell,
    evaluate_grid,
    load_run,
    parse_perturbation,
)
from torchrl_robust.evaluation.job import find_runs, run_grid_job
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

# lazy, so that ``python -m torchrl_robust.evaluation.report`` (or ``.record``) does not import the
# module twice
_LAZY = {
    "compare_across_seeds": "report",
    "compare_paired": "report",
    "write_report": "report",
    "record_sweep": "record",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
