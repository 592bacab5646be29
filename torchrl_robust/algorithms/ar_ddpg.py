"""AR-DDPG (Tessler et al., ICML 2019): a learned adversary actor, updated at a ratio K:1."""

from __future__ import annotations

from typing import Any

from tensordict.nn import TensorDictModuleBase
from torchrl.data import Bounded

from torchrl_robust.algorithms.base import RobustAlgorithm, register_algorithm
from torchrl_robust.algorithms.schedule import UpdateSchedule
from torchrl_robust.config import ARDDPGConfig, NetworkConfig
from torchrl_robust.modules.alpha import AlphaSchedule
from torchrl_robust.modules.networks import make_actor
from torchrl_robust.objectives import ARDDPGAdversaryLoss, RobustDDPGLoss

__all__ = ["ARDDPG"]


@register_algorithm
class ARDDPG(RobustAlgorithm):
    """AR-DDPG: the adversary is an actor network trained by :class:`~torchrl_robust.ARDDPGAdversaryLoss`.

    Examples:
        >>> from torchrl_robust.config import ARDDPGConfig
        >>> ARDDPG(ARDDPGConfig(update_ratio=1, schedule="alternate")).label
        'AR-DDPG (1:1, alternate)'
    """

    name = "ar_ddpg"
    config_class = ARDDPGConfig
    learned_adversary = True
    cfg: ARDDPGConfig

    def run_info(self, adversary: TensorDictModuleBase | None = None) -> dict[str, Any]:
        """Update ratio and schedule."""
        return {
            **super().run_info(),
            "update_ratio": int(self.cfg.update_ratio),
            "schedule": str(self.cfg.schedule),
        }

    def make_adversary(
        self, *, critic: TensorDictModuleBase, spec: Bounded, network: NetworkConfig, alpha: AlphaSchedule
    ) -> TensorDictModuleBase:
        """An actor network with the protagonist's architecture, writing ``adversary_action``."""
        return make_actor(spec, network, out_key="adversary_action")

    def make_losses(self, actor, critic, adversary, alpha, *, gamma):
        """The robust protagonist/critic loss (target adversary in the TD target) and the adversary's loss."""
        loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=alpha, delay_actor=True)
        loss.make_value_estimator(gamma=gamma)
        return loss, ARDDPGAdversaryLoss(actor, critic, adversary, alpha=alpha)

    def update_schedule(self) -> UpdateSchedule:
        """K protagonist updates per adversary update, ``extra`` or ``alternate``."""
        return UpdateSchedule(
            has_adversary=True, update_ratio=self.cfg.update_ratio, schedule=str(self.cfg.schedule)
        )
