"""A study report from a training sweep and its evaluation sweeps: tables, paired statistics, plots.

``python -m torchrl_robust.evaluation.report --train <sweep> --grid <sweep> [--actions <sweep>] --out <dir>
[--template <file>]`` writes ``results.md`` (generated tables, in the study's template: a
hand-written report next to it quotes them), ``results.json``, the three sweeps'
``summary_*.csv`` and ``heatmaps.png``, ``mass_curves.png``, ``learning_curves.png``, all in
``--out`` (with ``q_bias_curves.png`` and ``performance_profiles.png``); the input folders are
only read. ``--compare FIRST:SECOND`` (repeatable) declares the planned family of comparisons
that Holm's correction covers. ``--cost-benchmark <json>`` (a ``benchmarks/train_speed.py --out``
file) adds the algorithms' cost ratios measured on one machine (:mod:`~torchrl_robust.evaluation.cost`)
to the training-cost section: runs trained on machines of different speed cannot give them.
``--budget-targets 100 200 300`` adds, per planned comparison, the runs a side a study needs
to detect each of those differences, from this study's spread: what a bigger budget buys.
The third edition's readings, each only when asked (so the earlier reports rebuild unchanged):
``--equivalence-margin 300`` tests each planned pair's equivalence (TOST) within a margin fixed
before the runs, ``--by-gait`` repeats the planned comparisons over the hopping runs only, and
``--runs-cost`` gives each planned pair's cost ratio from the runs' own timings with a
bootstrap interval (the template sections ``$equivalence`` and ``$comparisons_hoppers``), and
``--primary-scores grid_mean worst_cell judge_attacked`` makes the verdicts follow Holm over the
planned pairs on the scores named primary in advance.

The steps, one module each: read (:mod:`~torchrl_robust.evaluation.study`), statistics
(:mod:`~torchrl_robust.evaluation.analysis`, with the SciPy, statsmodels and rliable calls of
:mod:`~torchrl_robust.evaluation.stats`, hence the ``stats`` extra; it says which comparison
answers which question),
render (:mod:`~torchrl_robust.evaluation.render`). This module writes the files and is the
CLI. The inputs can be live sweep folders or a study's record in git (the same layout).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from torchrl_robust.evaluation.analysis import (
    MIN_PAIRED_CONDITIONS,
    SCORES,
    StudyAnalysis,
    analyse_study,
    checked_targets,
    compare_paired,
    nominal_gait,
    run_scores,
)
from torchrl_robust.evaluation.render import check_template, render_markdown
from torchrl_robust.evaluation.stats import compare_across_seeds
from torchrl_robust.evaluation.study import load_episodes, load_training
from torchrl_robust.evaluation.summary import collect_rows, ordered_labels, write_summary_csv

__all__ = [
    "MIN_PAIRED_CONDITIONS",
    "SCORES",
    "compare_across_seeds",
    "compare_paired",
    "load_episodes",
    "load_training",
    "main",
    "nominal_gait",
    "run_scores",
    "write_report",
]


def _plots(out: Path, analysis: StudyAnalysis) -> list[Path]:
    # imported here: matplotlib is the optional ``plots`` extra
    from torchrl_robust.evaluation.plots import (
        plot_heatmaps,
        plot_learning_curves,
        plot_mass_curves,
        plot_profiles,
        read_summary,
    )

    grid_rows = read_summary(out / "summary_mass_friction.csv")
    runs_by_label = defaultdict(list)
    for r in analysis.training:
        runs_by_label[r["label"]].append(Path(r["run_dir"]))
    runs = {lb: runs_by_label[lb] for lb in ordered_labels(runs_by_label)}
    plots = [
        plot_heatmaps(grid_rows, out),
        plot_mass_curves(grid_rows, out),
        plot_learning_curves(runs, out),
        plot_learning_curves(
            runs, out, key="eval/q_bias_ratio", name="q_bias_curves.png", ylabel="critic Q / MC return"
        ),
        plot_profiles(analysis.profiles, out),
    ]
    return [p for p in plots if p is not None]


def write_report(
    train_dir: str | Path,
    grid_dir: str | Path,
    out_dir: str | Path,
    *,
    actions_dir: str | Path | None = None,
    subject: str = "EAR-DDPG",
    reference: str = "AR-DDPG (1:1)",
    template: str | Path | None = None,
    plots: bool = True,
    comparisons: list[tuple[str, str]] | None = None,
    cost_benchmark: str | Path | None = None,
    budget_targets: Sequence[float] = (),
    equivalence_margin: float | None = None,
    by_gait: bool = False,
    runs_cost: bool = False,
    primary_scores: Sequence[str] = (),
) -> dict[str, Any]:
    """Writes ``results.md``, ``results.json``, the summaries and plots to ``out_dir``; returns the JSON.

    Args:
        train_dir: the training sweep (or a record's ``train/``).
        grid_dir: the mass × friction evaluation sweep.
        out_dir: where every output goes; it must not be one of the input folders.
        actions_dir: the action-perturbation evaluation sweep, if any.
        subject: the algorithm compared with each other one.
        reference: the algorithm the training cost is relative to.
        template: a Markdown template file for ``results.md``
            (:func:`~torchrl_robust.evaluation.render.render_markdown`), or the package's default.
        plots: draw the figures (needs matplotlib).
        comparisons: the planned ``(first, second)`` pairs Holm corrects over
            (:func:`~.analysis.analyse_study`; default: ``subject`` against each other algorithm).
        cost_benchmark: a ``benchmarks/train_speed.py --out`` JSON timing the algorithms on one
            machine (:func:`~.cost.same_vm_cost`), shown beside the runs' own training cost.
        budget_targets: differences a bigger study should detect; each planned comparison
            gets the runs a side that takes (:func:`~.analysis.planned_comparisons`).
        equivalence_margin: the TOST margin fixed before the runs (the ``$equivalence`` section).
        by_gait: the planned pairs over hopping runs only too (``$comparisons_hoppers``).
        runs_cost: each planned pair's cost ratio from the runs' own timings, with an interval.
        primary_scores: the scores named primary in advance: the verdicts follow Holm over the
            planned pairs on these scores together.

    Raises:
        ValueError: ``out_dir`` is an input; or, before anything is written, a run lacks a
            cell another run of its sweep has, or a cell's mean return is not finite (the run
            and the cell are named: :func:`~.analysis.check_complete`).
    """
    out = Path(out_dir)
    sweeps = {"training": train_dir, "mass_friction": grid_dir, "action_perturbation": actions_dir}
    for name, sweep in sweeps.items():
        if sweep is not None and Path(sweep).resolve() == out.resolve():
            raise ValueError(
                f"the report's out_dir {out} is the {name} sweep it reads: pick another folder "
                "(the inputs are only read)."
            )
    benchmark = None if cost_benchmark is None else json.loads(Path(cost_benchmark).read_text())
    template_text = None if template is None else Path(template).read_text()
    if template_text is not None:
        check_template(template_text)  # before anything is written
    training = load_training(train_dir)
    episodes = load_episodes(grid_dir)
    actions = load_episodes(actions_dir) if actions_dir is not None else []
    # before anything is written: records the statistics refuse (a run without some cell, a NaN
    # return) leave no half-made report
    analysis = analyse_study(
        training,
        episodes,
        actions,
        subject=subject,
        reference=reference,
        comparisons=comparisons,
        cost_benchmark=benchmark,
        budget_targets=budget_targets,
        equivalence_margin=equivalence_margin,
        by_gait=by_gait,
        runs_cost=runs_cost,
        primary_scores=primary_scores,
    )
    markdown = render_markdown(analysis, template_text)

    out.mkdir(parents=True, exist_ok=True)
    for name, sweep in sweeps.items():
        if sweep is not None:
            write_summary_csv(collect_rows(sweep), out / f"summary_{name}.csv")
    drawn = _plots(out, analysis) if plots else []
    payload = {
        "sweeps": {k: None if v is None else str(v) for k, v in sweeps.items()},
        **analysis.to_json(),
        "plots": [p.name for p in drawn],
    }
    (out / "results.md").write_text(markdown)
    (out / "results.json").write_text(json.dumps(payload, indent=1, default=float))
    return payload


def _pair(parser: argparse.ArgumentParser, text: str) -> tuple[str, str]:
    # labels hold colons themselves ("AR-DDPG (1:1)"): split at the colon outside parentheses
    depth = 0
    for i, ch in enumerate(text):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if ch == ":" and depth == 0:
            return text[:i].strip(), text[i + 1 :].strip()
    parser.error(f"--compare {text!r}: expected FIRST:SECOND, e.g. 'EAR-DDPG:AR-DDPG (1:1)'")
    raise AssertionError  # parser.error exits


def main(argv: list[str] | None = None) -> int:
    """CLI: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=Path, required=True, help="the training sweep folder")
    parser.add_argument(
        "--grid", type=Path, required=True, help="the mass × friction evaluation sweep folder"
    )
    parser.add_argument("--actions", type=Path, help="the action-perturbation evaluation sweep folder")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--subject", default="EAR-DDPG")
    parser.add_argument("--reference", default="AR-DDPG (1:1)")
    parser.add_argument(
        "--compare",
        action="append",
        metavar="FIRST:SECOND",
        help="a planned comparison, e.g. 'EAR-DDPG:AR-DDPG (1:1)' (split at the ':' outside parentheses; "
        "repeatable: the family Holm corrects over; default: --subject against each other algorithm)",
    )
    parser.add_argument(
        "--template",
        type=Path,
        help="a Markdown template for results.md ($name sections; default: none of a study's prose)",
    )
    parser.add_argument(
        "--cost-benchmark",
        type=Path,
        help="a benchmarks/train_speed.py --out JSON: the algorithms' cost ratios on one machine",
    )
    parser.add_argument(
        "--budget-targets",
        type=float,
        nargs="+",
        default=[],
        metavar="DIFFERENCE",
        help="differences a bigger study should detect, e.g. 100 200 300: each planned comparison gets the "
        "runs a side that takes (80%% power, p <= 0.05 and Holm's strictest step)",
    )
    parser.add_argument(
        "--equivalence-margin",
        type=float,
        metavar="RETURN",
        help="a TOST margin fixed before the runs, e.g. 300: each planned pair's grid mean and worst cell "
        "are tested for equivalence within it (the $equivalence section)",
    )
    parser.add_argument(
        "--by-gait",
        action="store_true",
        help="also compare the planned pairs over the runs that hop at nominal dynamics only",
    )
    parser.add_argument(
        "--runs-cost",
        action="store_true",
        help="each planned pair's ratio of the runs' own median s / 1k steps, with a bootstrap CI",
    )
    parser.add_argument(
        "--primary-scores",
        nargs="+",
        default=[],
        choices=sorted(SCORES),
        metavar="SCORE",
        help="the scores named primary in advance, e.g. grid_mean worst_cell judge_attacked: the verdicts "
        "follow Holm over the planned pairs on these scores together (the others are reported only)",
    )
    parser.add_argument(
        "--no-plots",
        dest="plots",
        action="store_false",
        help="write the tables only (results.md, results.json, summaries): no matplotlib needed",
    )
    args = parser.parse_args(argv)
    for name in ("train", "grid", "actions"):
        path = getattr(args, name)
        if path is not None and not path.is_dir():
            parser.error(f"--{name} {path} is not a folder")
    if args.cost_benchmark is not None and not args.cost_benchmark.is_file():
        parser.error(f"--cost-benchmark {args.cost_benchmark} is not a file")
    if args.template is not None and not args.template.is_file():
        parser.error(f"--template {args.template} is not a file")
    comparisons = None if args.compare is None else [_pair(parser, c) for c in args.compare]
    try:  # before anything is read
        checked_targets(args.budget_targets)
    except ValueError as err:
        parser.error(f"--budget-targets: {err}")
    if args.equivalence_margin is not None and not args.equivalence_margin > 0:
        parser.error(f"--equivalence-margin {args.equivalence_margin:g}: give a positive return difference")
    payload = write_report(
        args.train,
        args.grid,
        args.out,
        actions_dir=args.actions,
        subject=args.subject,
        reference=args.reference,
        template=args.template,
        comparisons=comparisons,
        cost_benchmark=args.cost_benchmark,
        budget_targets=args.budget_targets,
        equivalence_margin=args.equivalence_margin,
        by_gait=args.by_gait,
        runs_cost=args.runs_cost,
        primary_scores=args.primary_scores,
        plots=args.plots,
    )
    print(f"[torchrl_robust] report -> {args.out / 'results.md'} ({len(payload['scores'])} runs scored)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
