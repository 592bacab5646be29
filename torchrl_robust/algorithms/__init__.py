"""Algorithms as objects: (AR/EAR-)DDPG, -TD3 and -SAC, selected by the ``algo`` config group."""

from torchrl_robust.algorithms.ar_ddpg import ARDDPG
from torchrl_robust.algorithms.base import (
    ALGORITHMS,
    RUN_INFO_KEYS,
    Algorithm,
    RobustAlgorithm,
    algorithm_class,
    make_algorithm,
    register_algorithm,
)
from torchrl_robust.algorithms.ddpg import DDPG
from torchrl_robust.algorithms.ear_ddpg import EARDDPG
from torchrl_robust.algorithms.sac import ARSAC, EARSAC, SAC
from torchrl_robust.algorithms.schedule import UpdateSchedule
from torchrl_robust.algorithms.td3 import ARTD3, EARTD3, TD3, DelayedUpdateSchedule

__all__ = [
    "ALGORITHMS",
    "ARDDPG",
    "ARSAC",
    "ARTD3",
    "DDPG",
    "EARDDPG",
    "EARSAC",
    "EARTD3",
    "RUN_INFO_KEYS",
    "SAC",
    "TD3",
    "Algorithm",
    "DelayedUpdateSchedule",
    "RobustAlgorithm",
    "UpdateSchedule",
    "algorithm_class",
    "label_of",
    "make_algorithm",
    "register_algorithm",
]


def label_of(info) -> str:
    """The display label of a recorded run (``result.json`` / ``grid.json`` run info with ``algo``).

    Unknown algorithm names are shown as they are; :func:`torchrl_robust.config.algo_label_of`, which needs
    no torch, is the same.

    Examples:
        >>> label_of({"algo": "ar_ddpg", "update_ratio": 10, "schedule": "extra"})
        'AR-DDPG (10:1)'
    """
    cls = ALGORITHMS.get(str(info["algo"]))
    return str(info["algo"]) if cls is None else cls.label_of(info)
