"""Which judge critic attacks each family: the Hopper studies' rule, fixed before any evaluation.

Usage (it prints ``<DDPG family's judge> <TD3 family's judge>``, ``- -`` until both judges have
finished, and each judge's ratio and ``m`` on stderr)::

    python -m torchrl_robust.evaluation.judges <record>/judges/train

A judge is a finished training run, trained apart from the runs it attacks (seed 100 of its
family's base algorithm, ``judge_ddpg/seed-100`` and ``judge_td3/seed-100`` under the folder),
whose critic searches the ``judge_vertex:α`` attacks. A judge's miscalibration is ``m = |ln r|``,
``r`` its final Q / MC-return ratio on its own nominal episodes (``final_q_bias_ratio`` in its
``result.json``). Each family keeps its own judge unless the other judge's ``m`` is less than half
of its own; then the better-calibrated judge attacks both. Only the judges' own training-time
checks enter the choice. The second edition fixed the rule (its ``DESIGN.md``) and the third keeps
it; ``docs/results/hopper-v4/choose_judges.py`` is this module's CLI under the second edition's name.

Examples:
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> root = Path(tempfile.mkdtemp())
    >>> for family, ratio in (("DDPG", 9.0), ("TD3", 1.1)):  # DDPG's judge overestimates 9x
    ...     (root / JUDGES[family]).mkdir(parents=True)
    ...     _ = (root / JUDGES[family] / "result.json").write_text(json.dumps({"final_q_bias_ratio": ratio}))
    >>> {family: str(run.relative_to(root)) for family, run in choose(root).items()}
    {'DDPG': 'judge_td3/seed-100', 'TD3': 'judge_td3/seed-100'}
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

__all__ = ["JUDGES", "choose", "main", "miscalibration", "q_mc_ratio"]

#: family (its base algorithm's display name) -> its judge's run folder under the judges' training folder
#: (seed 100 of that algorithm); the first family's judge is printed first
JUDGES = {"DDPG": "judge_ddpg/seed-100", "TD3": "judge_td3/seed-100"}


def q_mc_ratio(run: Path) -> float | None:
    """A finished judge run's final Q / MC-return ratio (``None`` where its result has none)."""
    return json.loads((run / "result.json").read_text()).get("final_q_bias_ratio")


def miscalibration(run: Path) -> float:
    """``|ln r|`` of a finished judge run; ``inf`` where its ratio is unknown or not positive."""
    ratio = q_mc_ratio(run)
    return abs(math.log(ratio)) if ratio is not None and ratio > 0 else math.inf


def choose(judges_dir: Path) -> dict[str, Path | None]:
    """Each family's judge under ``judges_dir``; ``None`` for both until both judges have finished.

    The rule compares the two judges, so no family is given a judge before the other judge
    is known: an evaluation started earlier could use a judge the rule then overturns.
    """
    runs = {family: judges_dir / sub for family, sub in JUDGES.items()}
    if not all((run / "result.json").exists() for run in runs.values()):
        return dict.fromkeys(JUDGES)
    m = {family: miscalibration(run) for family, run in runs.items()}
    chosen: dict[str, Path | None] = {}
    first, second = JUDGES
    for family, other in ((first, second), (second, first)):
        # the other family's judge only where it is more than twice as well calibrated
        chosen[family] = runs[other] if m[other] < m[family] / 2 else runs[family]
    return chosen


def main(argv: list[str]) -> int:
    """Prints the two families' judges (``-`` for none); 2 on a wrong argument count."""
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    judges_dir = Path(argv[0])
    for family, sub in JUDGES.items():  # the numbers the choice rests on, for the job log
        run = judges_dir / sub
        if (run / "result.json").exists():
            print(f"judge {family}: Q / MC {q_mc_ratio(run)}, m = {miscalibration(run):.3f}", file=sys.stderr)
        else:
            print(f"judge {family}: not finished ({run} has no result.json)", file=sys.stderr)
    chosen = choose(judges_dir)
    print(" ".join(str(chosen[f]) if chosen[f] is not None else "-" for f in JUDGES))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
