"""Which judge critic attacks each family (DESIGN.md, "Judge choice, fixed before any evaluation").

    python docs/results/hopper-v4/choose_judges.py <record>/judges/train
    -> "<DDPG family's judge> <TD3 family's judge>" ("- -" until both judges have finished);
       each judge's ratio and m on stderr

The rule lives in the package since the third edition, which keeps it:
:mod:`torchrl_robust.evaluation.judges` (``python -m torchrl_robust.evaluation.judges``). This
script is its CLI under the name the second edition's scripts and DESIGN.md use.
"""

from __future__ import annotations

import sys

from torchrl_robust.evaluation.judges import JUDGES, choose, main, miscalibration, q_mc_ratio

__all__ = ["JUDGES", "choose", "main", "miscalibration", "q_mc_ratio"]

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
