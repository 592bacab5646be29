"""The study report's inputs: a training sweep's runs and an evaluation sweep's run × cell records, labelled.

The report's read step, on :mod:`~torchrl_robust.evaluation.sweep` (which parses the
files) and the summary's algorithm labels. The inputs can be live sweep folders or a
study's record in git (:mod:`~torchrl_robust.evaluation.record`, the same layout); they
are only read.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from torchrl_robust.evaluation.summary import algo_label
from torchrl_robust.evaluation.sweep import evaluation_records, training_records

__all__ = ["cell_mean", "label_of", "load_episodes", "load_training", "stack_size"]


def label_of(record: Mapping[str, Any]) -> str:
    """The display label (:func:`~torchrl_robust.evaluation.summary.algo_label`) of a run's record."""
    return algo_label(record["algo"], record.get("update_ratio"), record.get("schedule"))


def cell_mean(row: Mapping[str, Any]) -> float:
    """Mean return over a run × cell row's episodes (its ``return_mean`` where the episodes are not kept).

    Examples:
        >>> cell_mean({"returns": [1.0, 2.0], "return_mean": 9.0}), cell_mean({"return_mean": 9.0})
        (1.5, 9.0)
    """
    if row.get("returns") is None:
        return float(row["return_mean"])
    return sum(row["returns"]) / len(row["returns"])


def stack_size(run: Mapping[str, Any]) -> int:
    """How many seeds the run's training job stacked (``seeds=``): 1 for a single run.

    A stacked job's ``train_time_s`` is the job's, shared by its seeds; its runs'
    ``sec_per_1k_steps`` are already divided by this.

    Examples:
        >>> stack_size({"seed_stack": {"seeds": [0, 1, 2]}}), stack_size({"seed": 0})
        (3, 1)
    """
    return len((run.get("seed_stack") or {}).get("seeds") or [None])


def load_training(train_dir: str | Path) -> list[dict[str, Any]]:
    """One dict per finished training job of the sweep: its ``result.json``, ``label`` and ``run_dir``.

    A run whose ``result.json`` says it did not finish (``status`` other than ``complete``)
    is left out: its timing and returns are not a finished run's.
    """
    return [
        {**r, "label": label_of(r)}
        for r in training_records(train_dir)
        if r.get("status", "complete") == "complete"
    ]


def load_episodes(eval_dir: str | Path) -> list[dict[str, Any]]:
    """One dict per run × cell of an evaluation sweep (:func:`~.sweep.evaluation_records`) with its ``label``.

    Only the ``ok`` runs: an ``unfinished``, ``duplicate`` or ``failed`` one is in the
    sweep's summary (with its status), never in a mean or a comparison.
    """
    return [{**r, "label": label_of(r)} for r in evaluation_records(eval_dir) if r["status"] == "ok"]
