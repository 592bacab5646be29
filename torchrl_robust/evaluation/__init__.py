"""Robustness evaluation: parameter and action-perturbation grids, sweep summaries, plots, study reports.

Layers, each importing only those below it (``tests/test_evaluation.py`` checks):

1. reading and numbers: :mod:`.sweep` (job folders, ``grid.json``, ``result.json``),
   :mod:`.stats` (SciPy intervals and tests), :mod:`.cost` (training cost on one machine);
2. evaluating and aggregating: :mod:`.grid`, :mod:`.summary` (``summary.csv``, algorithm labels),
   :mod:`.record`;
3. :mod:`.job` (the ``checkpoint=`` job), :mod:`.plots`, :mod:`.study` (the report's inputs);
4. :mod:`.analysis` (the report's statistics);
5. :mod:`.render` (the report's Markdown);
6. entry points: :mod:`.summarize` (Hydra callback, ``python -m torchrl_robust.evaluation``),
   :mod:`.report` (``python -m torchrl_robust.evaluation.report``).
"""

from torchrl_robust.evaluation.grid import (
    PERTURBATION_KINDS,
    Cell,
    evaluate_grid,
    load_run,
    parse_perturbation,
)
from torchrl_robust.evaluation.job import find_runs, run_grid_job
from torchrl_robust.evaluation.stats import compare_across_seeds, mean_ci
from torchrl_robust.evaluation.summarize import SummaryCallback, summarize_sweep
from torchrl_robust.evaluation.summary import algo_label, collect_rows, write_summary
from torchrl_robust.evaluation.sweep import job_dirs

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
    "job_dirs",
    "load_run",
    "mean_ci",
    "parse_perturbation",
    "record_sweep",
    "run_grid_job",
    "summarize_sweep",
    "write_report",
    "write_summary",
]

# lazy, so that ``python -m torchrl_robust.evaluation.report`` (or ``.record``) does not import the
# module twice
_LAZY = {
    "compare_paired": "analysis",
    "write_report": "report",
    "record_sweep": "record",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
