"""DDPG: the nominal baseline, trained at α = 0 (evaluated against the attack like the others)."""

from __future__ import annotations

from torchrl_robust.algorithms.base import Algorithm, register_algorithm
from torchrl_robust.config import DDPGConfig
from torchrl_robust.modules.alpha import AlphaSchedule

__all__ = ["DDPG"]


@register_algorithm
class DDPG(Algorithm):
    """Nominal DDPG: no adversary, α = 0 in training whatever the run's ``alpha``.

    Examples:
        >>> DDPG().alpha_schedule(0.1).value, DDPG().label
        (0.0, 'DDPG')
    """

    name = "ddpg"
    config_class = DDPGConfig

    def alpha_schedule(self, alpha: float) -> AlphaSchedule:
        """Always 0: the run's ``alpha`` is only the evaluation attack's strength."""
        return AlphaSchedule(0.0)
