"""Training cost measured on one machine: the ratios a study's own runs cannot give.

A study's runs are trained in many sessions, and a session's machine may run 1.5× faster or
slower than the next one's, so a ratio of two algorithms' per-run seconds mixes the machines
with the algorithms. ``benchmarks/train_speed.py`` times cases in interleaved rounds inside one
process (every round runs each case in turn, so machine noise hits all alike); this module turns
its JSON into the ratio of each algorithm to a reference at the same seeds per job (S),
paired round by round.

Examples:
    >>> bench = {"rows": [
    ...     {"label": "AR-DDPG (1:1)", "seeds": 1, "rounds": [10.0, 12.0]},
    ...     {"label": "EAR-DDPG", "seeds": 1, "rounds": [11.0, 12.0]},
    ... ]}
    >>> [(r["label"], r["ratio_median"]) for r in same_vm_cost(bench, "AR-DDPG (1:1)")]
    [('AR-DDPG (1:1)', 1.0), ('EAR-DDPG', 1.05)]
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping
from typing import Any

__all__ = ["same_vm_cost"]


def same_vm_cost(benchmark: Mapping[str, Any], reference: str) -> list[dict[str, Any]]:
    """Each (algorithm, S) of a ``train_speed.py`` JSON with its cost relative to ``reference``.

    The ratio is taken per round (case and reference timed in the same round, back to back)
    and summarised by its median and range, so a round the machine ran slow for both cancels.
    Rows of cases not labelled with an algorithm (the hand-written floor) and compiled twins
    (``<case>+compiled``, timed against their own references) are left out.

    Args:
        benchmark: ``train_speed.py --out`` JSON (``rows`` with ``label``, ``seeds``, ``rounds``).
        reference: the label every ratio is relative to (``"AR-DDPG (1:1)"``).

    Returns:
        One dict per labelled case, by S and in the benchmark's order within one S: ``label``, ``seeds`` (S),
        ``rounds`` (their number), ``sec_per_1k_median`` (per job step), ``sec_per_1k_per_seed``,
        and ``ratio_median``, ``ratio_min``, ``ratio_max`` (``None`` where no reference case
        ran at that S).

    Raises:
        ValueError: a row has no ``label`` (a JSON from before ``train_speed.py`` wrote one:
            measure again), or a case and its reference ran different numbers of rounds.
    """
    rows = [r for r in benchmark["rows"] if "+" not in str(r.get("case", ""))]  # compiled twins apart
    unlabelled = [r.get("case", "?") for r in rows if "label" not in r]
    if unlabelled:
        raise ValueError(
            f"benchmark rows {unlabelled} have no 'label': the JSON predates train_speed.py writing "
            "each case's algorithm label; measure again with benchmarks/train_speed.py --out."
        )
    rows = [r for r in rows if r["label"] is not None]
    refs = {int(r["seeds"]): r for r in rows if r["label"] == reference}
    out = []
    for r in sorted(rows, key=lambda r: int(r["seeds"])):  # stable: the benchmark's case order within S
        seeds, rounds = int(r["seeds"]), [float(t) for t in r["rounds"]]
        ref = refs.get(seeds)
        ratios = None
        if ref is not None:
            if len(ref["rounds"]) != len(rounds):
                raise ValueError(
                    f"{r['label']} at S = {seeds} ran {len(rounds)} rounds and {reference} "
                    f"{len(ref['rounds'])}: the ratio pairs rounds of one invocation."
                )
            ratios = [t / float(t_ref) for t, t_ref in zip(rounds, ref["rounds"], strict=True)]
        median = statistics.median(rounds)
        out.append(
            {
                "label": r["label"],
                "seeds": seeds,
                "rounds": len(rounds),
                "sec_per_1k_median": median,
                "sec_per_1k_per_seed": median / seeds,
                "ratio_median": None if ratios is None else statistics.median(ratios),
                "ratio_min": None if ratios is None else min(ratios),
                "ratio_max": None if ratios is None else max(ratios),
            }
        )
    return out
