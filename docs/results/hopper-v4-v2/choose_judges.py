"""Which judge critic attacks each family (DESIGN.md, "Judge choice, fixed before any evaluation").

    python docs/results/hopper-v4-v2/choose_judges.py <record>/judges/train
    -> "<DDPG family's judge> <TD3 family's judge>" ("-" where a family has none yet)

A judge's miscalibration is ``m = |ln r|``, ``r`` its final Q / MC-return ratio on its own nominal
episodes (``final_q_bias_ratio`` in its ``result.json``). Each family keeps its own judge (the seed-100
run of its base algorithm) unless the other judge's ``m`` is less than half of its own; then the
better-calibrated judge attacks both. Only the judges' own training-time checks enter the choice.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

JUDGES = {"ddpg": "judge_ddpg/seed-100", "td3": "judge_td3/seed-100"}


def miscalibration(run: Path) -> float:
    """``|ln r|`` of a finished judge run; ``inf`` where its ratio is unknown or not positive."""
    ratio = json.loads((run / "result.json").read_text()).get("final_q_bias_ratio")
    return abs(math.log(ratio)) if ratio is not None and ratio > 0 else math.inf


def choose(judges_dir: Path) -> dict[str, Path | None]:
    """Each family's judge under ``judges_dir``; ``None`` until the family's own judge has finished.

    The rule compares the two, so a family never borrows the other's judge because its own
    is not trained yet.
    """
    runs = {family: judges_dir / sub for family, sub in JUDGES.items()}
    found = {family: run for family, run in runs.items() if (run / "result.json").exists()}
    m = {family: miscalibration(run) for family, run in found.items()}
    chosen: dict[str, Path | None] = {}
    for family, other in (("ddpg", "td3"), ("td3", "ddpg")):
        own = found.get(family)
        if own is not None and other in found and m[other] < m[family] / 2:
            chosen[family] = found[other]  # the other family's judge is more than twice as well calibrated
        else:
            chosen[family] = own
    return chosen


def main(argv: list[str]) -> int:
    """Prints the two families' judges (``-`` for none); 2 on a wrong argument count."""
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    chosen = choose(Path(argv[0]))
    print(" ".join(str(chosen[f]) if chosen[f] is not None else "-" for f in ("ddpg", "td3")))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
