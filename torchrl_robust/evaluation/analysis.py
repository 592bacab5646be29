"""The study report's statistics: per-run scores, per-algorithm intervals, the two kinds of comparison.

Two kinds of comparison, because they answer different questions:

- **across training seeds** (the question "is algorithm A more robust than B?"): a
  score per run (e.g. the mean return over the whole mass × friction grid), then the
  difference of the algorithms' mean scores, with a percentile-bootstrap 95% interval
  (resampling each algorithm's runs) for its spread and an exact permutation test for
  the verdict (:func:`~torchrl_robust.evaluation.stats.compare_across_seeds`, SciPy).
  With 3 runs per algorithm the bootstrap interval under-covers, and no permutation
  p-value can fall below 0.1: such a comparison is *not significant* by construction,
  and the report says so.
- **planned comparisons, corrected** (the second edition's answer): the same across-seed
  test for a declared family of algorithm pairs, with Holm's step-down correction over the
  family (per score), Hedges' g with a bootstrap interval, and the smallest difference the
  run counts could detect with 80% power (:func:`planned_comparisons`).
- **paired over test conditions** (given these trained runs, where does A beat B?):
  per (cell, episode seed), the return averaged over each algorithm's runs; the
  conditions are shared (same episode seeds everywhere), so TorchRL's
  :func:`~torchrl.collectors.paired_comparison` applies (:func:`compare_paired`). Where
  some run's record has only cell means (:mod:`torchrl_robust.evaluation.record`), the
  conditions are cells. Its interval leaves out training-seed variance and must not be
  read as the answer to the first question.

Beside them, rliable's aggregates over runs × grid cells (:func:`grid_aggregates`: IQM,
mean and median with stratified-bootstrap intervals, performance profiles) and each run's
gait at nominal dynamics (:func:`gait_of`).

:func:`analyse_study` computes everything the report shows; rendering it is
:mod:`~torchrl_robust.evaluation.render`'s job.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torchrl.collectors import paired_comparison

from torchrl_robust.evaluation.cost import same_vm_cost
from torchrl_robust.evaluation.stats import (
    aggregate_intervals,
    compare_across_seeds,
    detectable_difference,
    effect_size,
    equivalence_test,
    holm_adjust,
    mean_ci,
    performance_profiles,
    permutation_min_runs,
    ratio_of_medians,
    runs_needed,
)
from torchrl_robust.evaluation.study import cell_mean, stack_size
from torchrl_robust.evaluation.summary import ordered_labels
from torchrl_robust.evaluation.sweep import RUN_CHECKS

__all__ = [
    "GAITS",
    "GAIT_MIN_LENGTH",
    "GAIT_MIN_RETURN_PER_STEP",
    "MIN_PAIRED_CONDITIONS",
    "SCORES",
    "StudyAnalysis",
    "analyse_study",
    "check_complete",
    "checked_targets",
    "compare_paired",
    "equivalence_comparisons",
    "gait_of",
    "grid_aggregates",
    "hoppers_only",
    "nominal_gait",
    "planned_comparisons",
    "run_checks",
    "run_scores",
]

#: fewer shared conditions than this: compare_paired gives the difference and interval, no verdict
MIN_PAIRED_CONDITIONS = 10

#: per-run robustness scores
SCORES = {
    "nominal": "return at mass × 1, friction × 1 (the action-perturbation sweep's `none`)",
    "grid_mean": "mean return over all mass × friction cells",
    "worst_cell": "lowest cell mean over the mass × friction grid",
    "mass_mean": "mean return over the masses at friction × 1",
    "attacked": "return under the vertex attack at the run's training α, nominal dynamics",
    "judge_attacked": "return under the judge critic's vertex attack at the training α, nominal dynamics",
}

#: Hopper-style gaits at nominal dynamics: a policy that stands collects about the alive bonus (1 per
#: step) for the whole episode, one that hops forward earns well over 2 per step, one that falls ends early
GAITS = ("hops", "stands", "falls")
#: a mean episode shorter than this (steps) falls (:func:`gait_of`)
GAIT_MIN_LENGTH = 500
#: a long episode earning more than this per step hops; no more, it stands (:func:`gait_of`)
GAIT_MIN_RETURN_PER_STEP = 2.0

RunKey = tuple[str, int]  # (label, training seed)

# how many incomplete runs, and missing cells of each, an error lists before it counts the rest
_LISTED = 5


def _run_name(row: Mapping[str, Any]) -> str:
    """``"EAR-DDPG seed 1 (<run_dir>, job <job>)"``: what names a run in an error."""
    where = [str(row[k]) if k == "run_dir" else f"job {row[k]}" for k in ("run_dir", "job") if row.get(k)]
    return f"{row['label']} seed {row['seed']}" + (f" ({', '.join(where)})" if where else "")


def _cell_name(kind: str, level: float, mass: float, friction: float) -> str:
    """``"mass 1.5, friction 1, none"``, ``"mass 1, friction 1, vertex:0.1"``: a cell in an error."""
    return f"mass {mass:g}, friction {friction:g}, " + (kind if kind == "none" else f"{kind}:{level:g}")


def _cell_of(row: Mapping[str, Any]) -> tuple[str, float, float, float]:
    return row["kind"], row["level"], row["mass"], row["friction"]


def _check_finite(sweep: str, rows: Sequence[dict]) -> None:
    """A ValueError naming the run and the cell of the first row whose mean return is NaN or infinite."""
    for r in rows:
        value = cell_mean(r)
        if not math.isfinite(value):
            raise ValueError(
                f"{sweep}: {_run_name(r)} has a mean return of {value} in the cell "
                f"{_cell_name(*_cell_of(r))} (returns {r.get('returns')}): a non-finite return cannot enter "
                "a mean, a worst cell or a comparison. Evaluate the run on that cell again (its job with "
                "resume=false), or correct its record."
            )


def check_complete(sweeps: Mapping[str, Sequence[dict]]) -> None:
    """Refuses rows whose means would silently be over fewer cells or runs, naming the run and the cell.

    Every run (``(label, seed)``) of any of the ``sweeps`` must have, in each sweep that has
    rows, every cell (mass, friction, perturbation, level) some run of that sweep has, and
    each cell's mean return must be finite. Otherwise a run's ``grid_mean`` or
    ``worst_cell`` would be over the cells it happens to have, an algorithm's mean at a
    cell (the body-mass table, the heatmaps, a paired condition) over the runs that happen
    to have it, and a NaN would drop a run from some statistics and poison others.

    Args:
        sweeps: a name for each sweep (``"the mass × friction sweep"``) → its rows
            (:func:`~.study.load_episodes`); a sweep without rows is not checked.

    Raises:
        ValueError: a run lacks cells (each such run and its missing cells are named), or a
            cell's mean return is NaN or infinite (the run, the cell and its returns are named).

    Examples:
        >>> def row(seed, mass):
        ...     return {"label": "DDPG", "seed": seed, "kind": "none", "level": 0.0, "mass": mass,
        ...             "friction": 1.0, "returns": [1.0]}
        >>> check_complete({"the grid": [row(0, 0.5), row(0, 1.0), row(1, 0.5), row(1, 1.0)]})
        >>> try:
        ...     check_complete({"the grid": [row(0, 0.5), row(0, 1.0), row(1, 0.5)]})
        ... except ValueError as err:
        ...     print(str(err).split(":")[:2])
        ['the grid', " DDPG seed 1 lacks 1 of the sweep's 2 cells (mass 1, friction 1, none)"]
    """
    runs: dict[RunKey, Mapping[str, Any]] = {}
    for rows in sweeps.values():
        for r in rows:
            runs.setdefault((r["label"], r["seed"]), r)
    for sweep, rows in sweeps.items():
        if not rows:
            continue
        _check_finite(sweep, rows)
        have: dict[RunKey, set] = defaultdict(set)
        for r in rows:
            have[(r["label"], r["seed"])].add(_cell_of(r))
        cells = set().union(*have.values())
        short = [(key, sorted(cells - have[key])) for key in sorted(runs) if have[key] != cells]
        if not short:
            continue
        listed = [
            f"{_run_name(runs[key])} lacks {len(missing)} of the sweep's {len(cells)} cells ("
            + "; ".join(_cell_name(*c) for c in missing[:_LISTED])
            + (f"; and {len(missing) - _LISTED} more" if len(missing) > _LISTED else "")
            + ")"
            for key, missing in short[:_LISTED]
        ]
        more = f", and {len(short) - _LISTED} more runs lack cells" if len(short) > _LISTED else ""
        raise ValueError(
            f"{sweep}: " + ", ".join(listed) + f"{more}: another run of the sweep has each of them, so the "
            "scores and per-cell means would be over fewer cells or runs than they say. Evaluate every run "
            "on the sweep's whole grid (rerun the job with the same grid.* overrides as the others: the "
            "runs evaluated are reused), or leave the run out of the sweep."
        )


def run_scores(episodes: Sequence[dict], actions: Sequence[dict] = ()) -> dict[RunKey, dict[str, float]]:
    """``(label, training seed)`` → the :data:`SCORES` of that run (NaN where a sweep lacks the cell).

    A score is NaN where no run has its cell (no action sweep, or no ``vertex`` at the
    training α): every run must have every cell of each sweep given, with finite returns
    (:func:`check_complete`), so no score is over fewer cells than another's.

    Args:
        episodes: rows of the mass × friction sweep (:func:`~.study.load_episodes`).
        actions: rows of the action-perturbation sweep, for ``nominal`` and ``attacked``.

    Raises:
        ValueError: a run lacks a cell another run of its sweep has, or a cell's mean
            return is not finite (:func:`check_complete` names the run and the cell).
    """
    check_complete({"the mass × friction sweep": episodes, "the action-perturbation sweep": actions})
    nan = float("nan")
    cells: dict[RunKey, dict[tuple[float, float], float]] = defaultdict(dict)
    for r in episodes:
        if r["kind"] == "none":
            cells[(r["label"], r["seed"])][(r["mass"], r["friction"])] = cell_mean(r)
    nominal, attacked, judged = {}, {}, {}
    for r in actions:
        if (r["mass"], r["friction"]) != (1.0, 1.0):
            continue
        if r["kind"] == "none":
            nominal[(r["label"], r["seed"])] = cell_mean(r)
        elif r["kind"] == "vertex" and r["level"] == r["alpha"]:
            attacked[(r["label"], r["seed"])] = cell_mean(r)
        elif r["kind"] == "judge_vertex" and r["level"] == r["alpha"]:
            judged[(r["label"], r["seed"])] = cell_mean(r)
    scores = {}
    for key in sorted(set(cells) | set(nominal)):
        grid = cells.get(key, {})
        at_nominal_friction = [v for (m, f), v in grid.items() if f == 1.0]
        scores[key] = {
            "nominal": nominal.get(key, grid.get((1.0, 1.0), nan)),
            "grid_mean": sum(grid.values()) / len(grid) if grid else nan,
            "worst_cell": min(grid.values()) if grid else nan,
            "mass_mean": sum(at_nominal_friction) / len(at_nominal_friction) if at_nominal_friction else nan,
            "attacked": attacked.get(key, nan),
            "judge_attacked": judged.get(key, nan),
        }
    return scores


def nominal_gait(actions: Sequence[dict]) -> dict[RunKey, dict[str, float]]:
    """``(label, seed)`` → mean episode length and return per step at nominal dynamics, no perturbation.

    Tells a policy that stands still (full-length episodes at about the alive bonus per
    step) from one that moves and falls. Runs whose record kept no episode lengths are
    left out.
    """
    out = {}
    for r in actions:
        if r["kind"] == "none" and (r["mass"], r["friction"]) == (1.0, 1.0) and r.get("lengths"):
            lengths = r["lengths"]
            gait = {
                "episode_length": sum(lengths) / len(lengths),
                "return_per_step": sum(r["returns"]) / sum(lengths),
            }
            out[(r["label"], r["seed"])] = {**gait, "gait": gait_of(gait)}
    return out


def gait_of(gait: dict[str, float] | None) -> str | None:
    """``hops``, ``stands`` or ``falls`` from a run's :func:`nominal_gait` entry (``None`` without one).

    Falls: mean episode shorter than :data:`GAIT_MIN_LENGTH` steps; hops: at least that long
    and more than :data:`GAIT_MIN_RETURN_PER_STEP` per step; stands: long and no more.

    Examples:
        >>> gait_of({"episode_length": 1000.0, "return_per_step": 3.1}), gait_of({"episode_length": 1000.0,
        ...     "return_per_step": 1.0}), gait_of({"episode_length": 120.0, "return_per_step": 2.5})
        ('hops', 'stands', 'falls')
    """
    if gait is None:
        return None
    if gait["episode_length"] < GAIT_MIN_LENGTH:
        return "falls"
    return "hops" if gait["return_per_step"] > GAIT_MIN_RETURN_PER_STEP else "stands"


def run_checks(episodes: Sequence[dict], actions: Sequence[dict] = ()) -> dict[RunKey, dict[str, Any]]:
    """``(label, seed)`` → the run's calibration and attack checks, as its evaluation recorded them.

    The action-perturbation sweep's record of the run where it has one, else the mass ×
    friction sweep's (both measure on the nominal cell with the grid's episode seeds). A
    run whose records predate the checks is left out.

    Examples:
        >>> row = {"label": "DDPG", "seed": 0, "q_bias": 0.5, "q_bias_ratio": 1.1, "attack_drop": 3.0}
        >>> checks = run_checks([row, {**row, "seed": 1, "q_bias": None}])
        >>> list(checks), checks[("DDPG", 0)]["attack_drop"], checks[("DDPG", 0)]["q_mean"]
        ([('DDPG', 0)], 3.0, None)
    """
    out: dict[RunKey, dict[str, Any]] = {}
    for r in [*actions, *episodes]:
        key = (r["label"], r["seed"])
        if key not in out and r.get("q_bias") is not None:
            out[key] = {k: r.get(k) for k in RUN_CHECKS}
    return out


def compare_paired(
    episodes: Sequence[dict], first: str, second: str, *, kind: str = "none", num_resamples: int = 10_000
) -> dict[str, Any] | None:
    """TorchRL's ``paired_comparison`` over the test conditions of ``kind`` cells both algorithms share.

    A condition is a (cell, episode seed) pair when every row involved keeps its episodes'
    returns, else a cell (a record rebuilt from cell means has no episodes; mixing the two
    units would weight runs unevenly). Each algorithm's return in a condition is the mean
    over its training runs; only the conditions both algorithms were evaluated on are used,
    and each of those must be had by every run of both (else one side's mean there would be
    over fewer runs than at the others). Under :data:`MIN_PAIRED_CONDITIONS` shared
    conditions there is no verdict (``significant`` is ``None``). ``None`` when they share no
    condition.

    Raises:
        ValueError: a run lacks a shared condition its algorithm's other runs have, or a cell's
            mean return is not finite (the run and the condition are named).
    """
    rows = [r for r in episodes if r["label"] in (first, second) and r["kind"] == kind]
    _check_finite(f"compare_paired({first!r}, {second!r}, kind={kind!r})", rows)
    by_episode = all(r.get("returns") is not None for r in rows)
    per: dict[str, dict[tuple, list[float]]] = {first: defaultdict(list), second: defaultdict(list)}
    had: dict[tuple, set[int]] = defaultdict(set)  # (label, condition) → the seeds of the runs that have it
    for r in rows:
        cell = (r["mass"], r["friction"], r["level"])
        if by_episode:
            for s, ret in zip(r["episode_seeds"], r["returns"], strict=True):
                per[r["label"]][(*cell, s)].append(ret)
                had[(r["label"], (*cell, s))].add(r["seed"])
        else:
            per[r["label"]][cell].append(cell_mean(r))
            had[(r["label"], cell)].add(r["seed"])
    shared = sorted(set(per[first]) & set(per[second]))
    if not shared:
        return None
    for label in (first, second):
        runs = {r["seed"]: r for r in rows if r["label"] == label}
        for c in shared:
            if missing := sorted(set(runs) - had[(label, c)]):
                where = _cell_name(kind, c[2], c[0], c[1]) + (f", episode seed {c[3]}" if by_episode else "")
                raise ValueError(
                    f"compare_paired({first!r}, {second!r}, kind={kind!r}): {_run_name(runs[missing[0]])}"
                    + (f" (and {len(missing) - 1} more of its runs)" if len(missing) > 1 else "")
                    + f" has no {where}, which the other runs of {label} have: {label}'s mean there would be "
                    "over fewer runs. Evaluate every run on the same grid and episode seeds."
                )
    a = torch.tensor([sum(per[first][c]) / len(per[first][c]) for c in shared], dtype=torch.float64)
    b = torch.tensor([sum(per[second][c]) / len(per[second][c]) for c in shared], dtype=torch.float64)
    out = paired_comparison(
        a, b, statistic="mean", num_resamples=num_resamples, generator=torch.Generator().manual_seed(0)
    )
    low, high = float(out["ci_low"]), float(out["ci_high"])
    return {
        "difference": float(out["estimate"]),
        "ci_low": low,
        "ci_high": high,
        "probability_of_improvement": float(out["probability_of_improvement"]),
        "conditions": len(shared),
        "unit": "cell × episode seed" if by_episode else "cell",
        # a bootstrap over a handful of conditions gives an interval, not evidence
        "significant": None if len(shared) < MIN_PAIRED_CONDITIONS else not low <= 0.0 <= high,
    }


@dataclass
class StudyAnalysis:
    """Everything a study report shows, computed once (:func:`analyse_study`).

    Attributes:
        subject: the algorithm compared with each other one (``"EAR-DDPG"``).
        reference: the algorithm the training cost is relative to (``"AR-DDPG (1:1)"``).
        training: the training runs (:func:`~.study.load_training`).
        labels: the algorithms with scores, in display order.
        metrics: the :data:`SCORES` some run has (a sweep left out leaves the others NaN).
        scores: :func:`run_scores`.
        gait: :func:`nominal_gait`.
        checks: :func:`run_checks`.
        per_algorithm: label → score → :func:`~.stats.mean_ci` over its runs.
        masses: the masses evaluated at friction × 1.
        mass_means: label → per mass the mean over runs at friction × 1 (``None`` where none).
        action_perturbations: label → ``kind:level`` → :func:`~.stats.mean_ci` over runs.
        timing: label → median s / 1k steps, runs, training hours (and how many runs know them).
        across_seeds: ``subject`` − each other label, per score (:func:`~.stats.compare_across_seeds`).
        paired: ``subject`` − each other label over shared conditions (:func:`compare_paired`).
        pairs: the planned comparisons' ``(first, second)`` labels.
        comparisons: :func:`planned_comparisons` of ``pairs`` (Holm-corrected per score).
        aggregates: label → rliable IQM / mean / median over runs × grid cells (:func:`grid_aggregates`).
        profiles: the performance profiles over the same matrices (:func:`grid_aggregates`).
        same_vm_cost: each algorithm's cost relative to ``reference`` measured on one machine in
            interleaved rounds (:func:`~.cost.same_vm_cost`; empty without a benchmark).
        equivalence: :func:`equivalence_comparisons` of ``pairs`` at the margin fixed in advance
            (empty without one); with ``by_gait``, the hoppers' rows too (``runs="hoppers"``).
        comparisons_hoppers: ``comparisons`` over the runs that hop at nominal dynamics only
            (:func:`hoppers_only`; ``None`` unless asked, empty where no pair has hoppers on both
            sides): a robustness difference that is not a gait one.
        runs_cost: per planned pair, ``first`` / ``second`` median s / 1k steps of the runs' own
            timings (:func:`~.stats.ratio_of_medians`; empty unless asked).
    """

    subject: str
    reference: str
    training: list[dict]
    labels: list[str]
    metrics: list[str]
    scores: dict[RunKey, dict[str, float]]
    gait: dict[RunKey, dict[str, float]]
    checks: dict[RunKey, dict[str, Any]]
    per_algorithm: dict[str, dict[str, dict]]
    masses: list[float]
    mass_means: dict[str, list[float | None]]
    action_perturbations: dict[str, dict[str, dict]]
    timing: dict[str, dict[str, float]]
    across_seeds: list[dict]
    paired: list[dict]
    pairs: list[tuple[str, str]]
    comparisons: list[dict]
    aggregates: dict[str, dict[str, float]]
    profiles: dict[str, Any]
    same_vm_cost: list[dict] = field(default_factory=list)
    equivalence: list[dict] = field(default_factory=list)
    comparisons_hoppers: list[dict] | None = None
    runs_cost: list[dict] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The numbers of ``results.json``, keyed ``"<label>|seed=<seed>"`` where per run."""
        return {
            "timing": self.timing,
            "scores": {f"{lb}|seed={seed}": s for (lb, seed), s in sorted(self.scores.items())},
            "nominal_gait": {f"{lb}|seed={seed}": g for (lb, seed), g in sorted(self.gait.items())},
            "run_checks": {f"{lb}|seed={seed}": c for (lb, seed), c in sorted(self.checks.items())},
            "per_algorithm": self.per_algorithm,
            "action_perturbations": self.action_perturbations,
            "across_seeds": self.across_seeds,
            "paired": self.paired,
            "comparisons": self.comparisons,
            "aggregates": self.aggregates,
            "profiles": self.profiles,
            # only with a benchmark: a report made without one keeps its results.json as it was
            **({"same_vm_cost": self.same_vm_cost} if self.same_vm_cost else {}),
            # the third edition's readings, only where asked: the earlier reports' JSON stays as it was
            **({"equivalence": self.equivalence} if self.equivalence else {}),
            **(
                {"comparisons_hoppers": self.comparisons_hoppers}
                if self.comparisons_hoppers is not None
                else {}
            ),
            **({"runs_cost": self.runs_cost} if self.runs_cost else {}),
        }


def _run_means(rows: Sequence[dict], label: str, **match) -> list[float]:
    """Each run's mean episode return in the rows of ``label`` whose fields equal ``match``."""
    return [cell_mean(r) for r in rows if r["label"] == label and all(r[k] == v for k, v in match.items())]


def _timing(training: Sequence[dict]) -> dict[str, dict[str, float]]:
    by_label = defaultdict(list)
    for r in training:
        by_label[r["label"]].append(r)
    out = {}
    for lb in ordered_labels(by_label):
        runs = by_label[lb]
        # a record rebuilt from a published table may not know a run's training time
        # a seed-stacked job's time is its S seeds' together: count it once, not once per seed (a stack
        # finishes its seeds together, so a job's seeds are recorded together)
        known = [r["train_time_s"] / stack_size(r) for r in runs if r.get("train_time_s") is not None]
        out[lb] = {
            # statistics.median averages the two middle values (torch's median takes the lower one)
            "sec_per_1k_median": statistics.median(r["sec_per_1k_steps"] for r in runs),
            "runs": len(runs),
            "train_hours": sum(known) / 3600,
            "train_hours_runs": len(known),
        }
    return out


def _action_stats(actions: Sequence[dict]) -> dict[str, dict[str, dict]]:
    conditions = sorted({(r["kind"], r["level"]) for r in actions}, key=lambda c: (c[0] != "none", c))
    stats: dict[str, dict[str, dict]] = defaultdict(dict)
    for lb in ordered_labels({r["label"] for r in actions}):
        for kind, level in conditions:
            name = f"{kind}:{level:g}" if kind != "none" else "none"
            stats[lb][name] = mean_ci(_run_means(actions, lb, kind=kind, level=level))
    return dict(stats)


def _per_run(scores: dict, label: str, metric: str) -> list[float]:
    return [s[metric] for (lb, _), s in sorted(scores.items()) if lb == label and s[metric] == s[metric]]


def checked_targets(targets: Sequence[float]) -> list[float]:
    """``targets`` as floats, each a positive finite difference; a ValueError names a bad one.

    Examples:
        >>> checked_targets((100, 200.0))
        [100.0, 200.0]
    """
    out = [float(t) for t in targets]  # once: a generator would be spent by the check
    bad = [t for t in out if not (t > 0 and math.isfinite(t))]
    if bad:
        raise ValueError(
            f"target differences must be positive finite return differences (e.g. 200), got {bad} in {out}"
        )
    return out


def planned_comparisons(
    scores: dict[RunKey, dict[str, float]],
    pairs: Sequence[tuple[str, str]],
    metrics: Sequence[str],
    targets: Sequence[float] = (),
    primary: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """The declared family of across-seed comparisons, per score, with Holm's correction over the family.

    For each score and each ``(first, second)`` pair with runs on both sides:
    :func:`~.stats.compare_across_seeds` (difference, bootstrap CI, permutation p), Hedges'
    g with its bootstrap CI (:func:`~.stats.effect_size`), ``p_holm`` (Holm over the planned
    pairs of that score: the family-wise error of the family held at 5%), ``significant_holm``,
    and the smallest difference these run counts detect with 80% power at p ≤ 0.05
    (``detectable``) and at Holm's strictest step, p ≤ 0.05 / family size
    (``detectable_holm``), from the pair's pooled SD; ``inf`` where the permutation test's
    smallest possible p (``min_p``: 0.029 at 4 vs 4 runs, 0.0079 at 5 vs 5) is above that
    level, since then no difference at all can pass. ``family`` is the number of planned
    pairs: a pair without runs yet, or without a p-value (one run a side), counts as a test
    that rejects nothing (p = 1), so a partial study's corrections are those of the whole
    plan, never laxer. ``p_holm_all_scores`` is Holm over every planned pair on every score
    (``len(pairs) × len(metrics)`` tests, the missing ones at p = 1): the family-wise error of
    any claim on any score held at 5%, for a reader who counts a pair as different when one
    of its scores is. With ``primary`` scores named in advance, ``p_holm_primary`` is Holm over
    every planned pair on those scores only (``len(pairs) × len(primary)`` tests, the missing at
    p = 1), ``primary`` says whether a row is in that family (a secondary score's row has NaN
    there: it is reported, not tested in the family), and a primary row's
    ``detectable_holm_primary`` (and each ``runs_needed`` entry's ``runs_holm_primary``) is the
    power at that family's strictest step, 0.05 / (pairs × primary scores).

    ``targets`` sizes a bigger study from this one's spread: for each target difference,
    ``runs_needed`` holds the runs a side it takes to detect it with 80% power
    (:func:`~.stats.runs_needed`, at least :func:`~.stats.permutation_min_runs`, below which
    the permutation test cannot pass at all) at p ≤ 0.05 (``runs``) and at Holm's strictest
    step (``runs_holm``); empty where the pooled SD is not a positive number (one run a side,
    or identical scores), and absent without ``targets``.

    Examples:
        >>> scores = {("A", s): {"m": 10.0 + s} for s in range(4)}
        >>> scores |= {("B", s): {"m": float(s)} for s in range(4)}
        >>> (c,) = planned_comparisons(scores, [("A", "B")], ["m"])
        >>> c["difference"], round(c["p_holm"], 3), c["significant_holm"], c["family"]
        (10.0, 0.029, True, 1)
        >>> scores |= {("C", s): {"m": 3.0 * s} for s in range(4)}  # pooled SD with A: 2.89
        >>> _, c = planned_comparisons(scores, [("A", "B"), ("A", "C")], ["m"], targets=[2.0, 20.0])
        >>> c["runs_needed"]  # 20: a t test needs 2-3 a side, the permutation test 4 (5 at Holm's 0.025)
        [{'difference': 2.0, 'runs': 34, 'runs_holm': 41}, {'difference': 20.0, 'runs': 4, 'runs_holm': 5}]
    """
    targets = checked_targets(targets)
    out: list[dict[str, Any]] = []
    if not pairs:
        return out
    for m in metrics:
        rows = []
        for first, second in pairs:
            a, b = _per_run(scores, first, m), _per_run(scores, second, m)
            if not a or not b:
                continue
            row = {
                "first": first,
                "second": second,
                "metric": m,
                **compare_across_seeds(a, b),
                **effect_size(a, b),
            }
            rows.append(row)
        # a pair not run yet, or without a p (one run a side), is a test that rejects nothing: p = 1
        # keeps it in the family, so the others' corrections are those of the whole plan
        raw = [r["p_permutation"] for r in rows]
        adjusted = holm_adjust([p if p == p else 1.0 for p in raw] + [1.0] * (len(pairs) - len(rows)))
        strictest = 0.05 / len(pairs)
        # below these run counts the permutation test cannot pass at all, whatever the t test says
        floor, floor_holm = permutation_min_runs(0.05), permutation_min_runs(strictest)
        for row, p, p_raw in zip(rows, adjusted, raw):
            sd, n, k = row["pooled_sd"], row["n_first"], row["n_second"]
            row.update(
                family=len(pairs),
                p_holm=p if p_raw == p_raw else float("nan"),
                significant_holm=None if p_raw != p_raw else bool(p <= 0.05),
                # no difference is detectable where the permutation test cannot reach the level at all
                detectable=detectable_difference(sd, n, k) if row["min_p"] <= 0.05 else float("inf"),
                detectable_holm=detectable_difference(sd, n, k, alpha=strictest)
                if row["min_p"] <= strictest
                else float("inf"),
            )
            if targets:  # only when asked: a report without targets keeps the keys it always had
                row["runs_needed"] = (
                    [
                        {
                            "difference": t,
                            "runs": max(runs_needed(sd, t), floor),
                            "runs_holm": max(runs_needed(sd, t, alpha=strictest), floor_holm),
                        }
                        for t in targets
                    ]
                    if sd > 0 and math.isfinite(sd)
                    else []
                )
        out += rows
    # across scores too: one family of every pair on every score (the absent ones rejecting nothing)
    raw = [r["p_permutation"] for r in out]
    adjusted = holm_adjust(
        [p if p == p else 1.0 for p in raw] + [1.0] * (len(pairs) * len(metrics) - len(out))
    )
    for row, p, p_raw in zip(out, adjusted, raw):
        row["p_holm_all_scores"] = p if p_raw == p_raw else float("nan")
    if primary:  # only when named: the earlier reports' rows keep the keys they had
        primary = list(dict.fromkeys(primary))  # a score named twice is one family member
        unknown = set(primary) - set(SCORES)
        if unknown:
            raise ValueError(f"primary scores {sorted(unknown)} are not scores: one of {sorted(SCORES)}.")
        size = len(pairs) * len(primary)
        family = [r for r in out if r["metric"] in primary]
        raw = [r["p_permutation"] for r in family]
        adjusted = holm_adjust([p if p == p else 1.0 for p in raw] + [1.0] * (size - len(family)))
        for row in out:
            row.update(primary=row["metric"] in primary, p_holm_primary=float("nan"))
        # the power of the verdict's own family: its strictest step is 0.05 / (pairs x primary scores)
        strictest, floor = 0.05 / size, permutation_min_runs(0.05 / size)
        for row, p, p_raw in zip(family, adjusted, raw):
            sd, n, k = row["pooled_sd"], row["n_first"], row["n_second"]
            row["p_holm_primary"] = p if p_raw == p_raw else float("nan")
            row["detectable_holm_primary"] = (
                detectable_difference(sd, n, k, alpha=strictest)
                if row["min_p"] <= strictest
                else float("inf")
            )
            for t in row.get("runs_needed", []):
                t["runs_holm_primary"] = max(runs_needed(sd, t["difference"], alpha=strictest), floor)
    return out


def equivalence_comparisons(
    scores: dict[RunKey, dict[str, float]],
    pairs: Sequence[tuple[str, str]],
    metrics: Sequence[str],
    margin: float,
) -> list[dict[str, Any]]:
    """TOST of each planned pair on each score: is ``first - second`` inside ``±margin``?

    :func:`~.stats.equivalence_test` (statsmodels' ``ttost_ind``) per ``(pair, score)`` with
    runs on both sides. Not corrected for multiplicity: a claim of equivalence needs both
    one-sided tests of its own pair and score to reject, and a study claims equivalence on a
    pair only where every score it names does, which keeps the error of that claim at
    ``alpha`` (intersection-union). Fix ``margin`` before the runs.

    Examples:
        >>> scores = {("A", s): {"m": 2000.0 + 10 * s} for s in range(4)}
        >>> scores |= {("B", s): {"m": 1990.0 + 12 * s} for s in range(4)}
        >>> (row,) = equivalence_comparisons(scores, [("A", "B")], ["m"], 300.0)
        >>> row["first"], row["second"], row["difference"], row["equivalent"]
        ('A', 'B', 7.0, True)
    """
    out = []
    for m in metrics:
        for first, second in pairs:
            a, b = _per_run(scores, first, m), _per_run(scores, second, m)
            if a and b:
                out.append({"first": first, "second": second, "metric": m, **equivalence_test(a, b, margin)})
    return out


def hoppers_only(
    scores: dict[RunKey, dict[str, float]], gait: dict[RunKey, dict[str, float]]
) -> dict[RunKey, dict[str, float]]:
    """The scores of the runs whose nominal gait (:func:`nominal_gait`) is ``hops``; a run without one is out.

    Examples:
        >>> scores = {("A", 0): {"m": 1.0}, ("A", 1): {"m": 2.0}, ("A", 2): {"m": 3.0}}
        >>> gait = {("A", 0): {"gait": "hops"}, ("A", 1): {"gait": "falls"}}
        >>> list(hoppers_only(scores, gait))
        [('A', 0)]
    """
    return {key: s for key, s in scores.items() if gait.get(key, {}).get("gait") == "hops"}


def _cell_matrix(episodes: Sequence[dict], label: str, cells: list[tuple]) -> list[list[float]]:
    by_run: dict[int, dict[tuple, float]] = defaultdict(dict)
    for r in episodes:
        if r["label"] == label and r["kind"] == "none":
            by_run[r["seed"]][(r["mass"], r["friction"])] = cell_mean(r)
    return [[by_run[seed][c] for c in cells] for seed in sorted(by_run)]


def grid_aggregates(
    episodes: Sequence[dict], labels: Sequence[str], *, num_taus: int = 41, reps: int = 5_000, seed: int = 0
) -> tuple[dict[str, dict[str, float]], dict[str, Any]]:
    """The rliable aggregates per algorithm over its runs × the mass × friction cells every run has.

    Each run's score on a cell is its mean episode return there; the tasks are the cells
    that every run of every algorithm was evaluated on (so the matrices line up; the report's
    rows have every cell for every run, :func:`check_complete`). Returns
    ``(aggregates, profiles)``: label → :func:`~.stats.aggregate_intervals`, and
    ``{"tau": [...], label: {"fraction", "ci_low", "ci_high"}}``
    (:func:`~.stats.performance_profiles`) at ``num_taus`` return thresholds from 0 to the
    highest score. Both empty without such cells.

    Raises:
        ValueError: a cell's mean return is NaN or infinite (the run and the cell are named).
    """
    # rliable refuses a NaN score without saying whose: name the run and the cell first
    _check_finite("grid_aggregates", [r for r in episodes if r["kind"] == "none" and r["label"] in labels])
    present: dict[tuple, set] = defaultdict(set)
    runs = {(r["label"], r["seed"]) for r in episodes if r["kind"] == "none" and r["label"] in labels}
    for r in episodes:
        if r["kind"] == "none" and r["label"] in labels:
            present[(r["mass"], r["friction"])].add((r["label"], r["seed"]))
    cells = sorted(c for c, have in present.items() if have == runs)
    if not cells:
        return {}, {}
    matrices = {lb: _cell_matrix(episodes, lb, cells) for lb in labels}
    matrices = {lb: m for lb, m in matrices.items() if m}
    aggregates = aggregate_intervals(matrices, reps=reps, seed=seed)
    top = max(max(max(row) for row in m) for m in matrices.values())
    taus = [top * i / (num_taus - 1) for i in range(num_taus)] if top > 0 else [0.0]
    profiles = performance_profiles(matrices, taus, reps=min(reps, 2_000), seed=seed)
    return aggregates, {"tau": taus, "cells": len(cells), **{lb: {k: v for k, v in p.items() if k != "tau"}
                                                               for lb, p in profiles.items()}}  # fmt: skip


def _across_seeds(scores: dict, labels: list[str], metrics: list[str], subject: str) -> list[dict]:
    def per_run(label: str, metric: str) -> list[float]:
        return [s[metric] for (lb, _), s in sorted(scores.items()) if lb == label]

    if subject not in labels:
        return []
    return [
        {
            "first": subject,
            "second": other,
            "metric": m,
            **compare_across_seeds(per_run(subject, m), per_run(other, m)),
        }
        for other in labels
        if other != subject
        for m in metrics
    ]


def _paired(episodes: Sequence[dict], actions: Sequence[dict], labels: list[str], subject: str) -> list[dict]:
    out = []
    for other in [lb for lb in labels if lb != subject]:
        for name, source, kind in (
            ("mass × friction grid", episodes, "none"),
            ("vertex attacks", actions, "vertex"),
        ):
            c = compare_paired(source, subject, other, kind=kind) if source else None
            if c is not None:
                out.append({"first": subject, "second": other, "conditions_of": name, **c})
    return out


def analyse_study(
    training: Sequence[dict],
    episodes: Sequence[dict],
    actions: Sequence[dict] = (),
    *,
    subject: str = "EAR-DDPG",
    reference: str = "AR-DDPG (1:1)",
    comparisons: Sequence[tuple[str, str]] | None = None,
    reps: int = 5_000,
    cost_benchmark: Mapping[str, Any] | None = None,
    budget_targets: Sequence[float] = (),
    equivalence_margin: float | None = None,
    equivalence_metrics: Sequence[str] = ("grid_mean", "worst_cell"),
    by_gait: bool = False,
    runs_cost: bool = False,
    primary_scores: Sequence[str] = (),
) -> StudyAnalysis:
    """Scores every run and compares ``subject`` with each other algorithm, both ways.

    Args:
        training: the training runs (:func:`~.study.load_training`).
        episodes: the mass × friction sweep's rows (:func:`~.study.load_episodes`).
        actions: the action-perturbation sweep's rows (may be empty).
        subject: the algorithm compared with each other one.
        reference: the algorithm the training cost is relative to.
        comparisons: the planned ``(first, second)`` pairs, the family Holm corrects over;
            ``None``: ``subject`` against each other algorithm.
        reps: bootstrap resamples of rliable's intervals.
        cost_benchmark: a ``benchmarks/train_speed.py`` JSON timing the algorithms on one machine
            (:func:`~.cost.same_vm_cost`), for the cost ratio the runs' own timings, from
            machines of different speed, cannot give.
        budget_targets: differences (in the scores' units) a bigger study should detect:
            each planned comparison then says how many runs a side that takes
            (:func:`planned_comparisons`' ``runs_needed``).
        equivalence_margin: the TOST margin fixed before the runs: each planned pair's
            ``equivalence_metrics`` are tested for equivalence (:func:`equivalence_comparisons`).
        equivalence_metrics: the scores the equivalence claim names.
        by_gait: also compare the planned pairs over the hopping runs only (:func:`hoppers_only`,
            the same family size), and with a margin test their equivalence there too.
        runs_cost: each planned pair's ``first`` / ``second`` ratio of the runs' own median s / 1k
            steps (:func:`~.stats.ratio_of_medians`), for a cost claim from the study's own runs.
        primary_scores: the scores named primary in advance: Holm then also runs over the
            planned pairs on these scores only (:func:`planned_comparisons`' ``p_holm_primary``).

    A planned pair naming an algorithm without scored runs (not trained or evaluated yet, or
    a typo) gets no row and still counts in its family (:func:`planned_comparisons`); the
    report lists it as planned without runs.
    """
    budget_targets = checked_targets(budget_targets)  # before any scoring
    if equivalence_margin is not None and not 0 < equivalence_margin < math.inf:
        raise ValueError(
            f"equivalence_margin must be a positive return difference, got {equivalence_margin!r}."
        )
    primary_scores = list(primary_scores)
    for name, named in (("equivalence_metrics", equivalence_metrics), ("primary_scores", primary_scores)):
        unknown = set(named) - set(SCORES)
        if unknown:
            raise ValueError(f"{name} {sorted(unknown)} are not scores: one of {sorted(SCORES)}.")
    scores = run_scores(episodes, actions)
    labels = ordered_labels({lb for lb, _ in scores})
    metrics = [m for m in SCORES if any(s[m] == s[m] for s in scores.values())]  # NaN != NaN
    if comparisons is None:
        pairs = [(subject, lb) for lb in labels if lb != subject] if subject in labels else []
    else:
        pairs = [(str(a), str(b)) for a, b in comparisons]
    aggregates, profiles = grid_aggregates(episodes, labels, reps=reps)
    per_algorithm = {
        lb: {m: mean_ci([s[m] for (label, _), s in sorted(scores.items()) if label == lb]) for m in metrics}
        for lb in labels
    }
    masses = sorted({r["mass"] for r in episodes if r["kind"] == "none" and r["friction"] == 1.0})
    mass_means = {}
    for lb in labels:
        means = [_run_means(episodes, lb, kind="none", mass=m, friction=1.0) for m in masses]
        mass_means[lb] = [sum(v) / len(v) if v else None for v in means]
    gait = nominal_gait(actions)
    if equivalence_margin is not None and scores and set(equivalence_metrics) - set(metrics):
        # the claim is on every score it names: one without values would drop out of it unseen
        raise ValueError(
            f"equivalence_metrics {sorted(set(equivalence_metrics) - set(metrics))} have no values in these "
            "records (is the mass × friction sweep given?): the equivalence claim names them."
        )
    tested = list(equivalence_metrics)
    readings = [("all", scores)] + ([("hoppers", hoppers_only(scores, gait))] if by_gait else [])
    equivalence = []
    if equivalence_margin is not None:
        for runs, chosen in readings:
            rows = equivalence_comparisons(chosen, pairs, tested, equivalence_margin)
            equivalence += [{**row, "runs": runs} for row in rows] if by_gait else rows
    cost = []
    if runs_cost:
        per_run = defaultdict(list)
        for r in training:
            per_run[r["label"]].append(r["sec_per_1k_steps"])
        cost = [
            {"first": a, "second": b, **ratio_of_medians(per_run[a], per_run[b])}
            for a, b in pairs
            if per_run[a] and per_run[b]
        ]
    return StudyAnalysis(
        subject=subject,
        reference=reference,
        training=list(training),
        labels=labels,
        metrics=metrics,
        scores=scores,
        gait=gait,
        checks=run_checks(episodes, actions),
        per_algorithm=per_algorithm,
        masses=masses,
        mass_means=mass_means,
        action_perturbations=_action_stats(actions) if actions else {},
        timing=_timing(training),
        across_seeds=_across_seeds(scores, labels, metrics, subject),
        paired=_paired(episodes, actions, labels, subject),
        pairs=pairs,
        comparisons=planned_comparisons(scores, pairs, metrics, budget_targets, primary_scores),
        aggregates=aggregates,
        profiles=profiles,
        same_vm_cost=[] if cost_benchmark is None else same_vm_cost(cost_benchmark, reference),
        equivalence=equivalence,
        comparisons_hoppers=planned_comparisons(readings[-1][1], pairs, metrics, primary=primary_scores)
        if by_gait
        else None,
        runs_cost=cost,
    )
