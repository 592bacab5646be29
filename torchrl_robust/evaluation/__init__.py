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

from typing import TYPE_CHECKING

from torchrl_robust._lazy import lazy_exports

# imported on first use (torchrl_robust._lazy): the sweep summary callback, which Hydra builds for
# every run.py command, then costs no torch import; nor does ``python -m ...report`` import a module twice
_EXPORTS = {
    **dict.fromkeys(
        ["PERTURBATION_KINDS", "Cell", "evaluate_grid", "load_run", "parse_perturbation"], f"{__name__}.grid"
    ),
    **dict.fromkeys(["find_runs", "run_grid_job"], f"{__name__}.job"),
    **dict.fromkeys(["compare_across_seeds", "mean_ci"], f"{__name__}.stats"),
    **dict.fromkeys(["SummaryCallback", "summarize_sweep"], f"{__name__}.summarize"),
    **dict.fromkeys(["algo_label", "collect_rows", "write_summary"], f"{__name__}.summary"),
    "job_dirs": f"{__name__}.sweep",
    "compare_paired": f"{__name__}.analysis",
    "write_report": f"{__name__}.report",
    "record_sweep": f"{__name__}.record",
}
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
__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)

if TYPE_CHECKING:
    from torchrl_robust.evaluation.analysis import compare_paired
    from torchrl_robust.evaluation.grid import (
        PERTURBATION_KINDS,
        Cell,
        evaluate_grid,
        load_run,
        parse_perturbation,
    )
    from torchrl_robust.evaluation.job import find_runs, run_grid_job
    from torchrl_robust.evaluation.record import record_sweep
    from torchrl_robust.evaluation.report import write_report
    from torchrl_robust.evaluation.stats import compare_across_seeds, mean_ci
    from torchrl_robust.evaluation.summarize import SummaryCallback, summarize_sweep
    from torchrl_robust.evaluation.summary import algo_label, collect_rows, write_summary
    from torchrl_robust.evaluation.sweep import job_dirs
