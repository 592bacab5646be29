"""The SAC family: SAC, AR-SAC and EAR-SAC (twin critics, a ``TanhNormal`` policy, a learned temperature).

Each is its DDPG-based sibling (:class:`~torchrl_robust.algorithms.DDPG`,
:class:`~torchrl_robust.algorithms.ARDDPG`, :class:`~torchrl_robust.algorithms.EARDDPG`: same
adversary, α schedule, update schedule and labels' ratio/schedule) with SAC's stochastic actor and
loss (:class:`~torchrl_robust.RobustSACLoss`), the twin critics as the critic optimiser's
parameters, and the temperature stepped with the protagonist. SAC explores by sampling its
policy, so the ``exploration`` group's additive noise is not used.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Bounded
from torchrl.objectives import LossModule

from torchrl_robust.algorithms.ar_ddpg import ARDDPG
from torchrl_robust.algorithms.base import critics_in_a_loop, register_algorithm
from torchrl_robust.algorithms.ddpg import DDPG
from torchrl_robust.algorithms.ear_ddpg import EARDDPG
from torchrl_robust.config import ARSACConfig, EARSACConfig, NetworkConfig, SACConfig
from torchrl_robust.modules.alpha import AlphaSchedule
from torchrl_robust.modules.networks import make_stochastic_actor
from torchrl_robust.objectives import ARSACAdversaryLoss, RobustSACLoss
from torchrl_robust.objectives.robust_td3 import action_spec_of

__all__ = ["ARSAC", "EARSAC", "SAC"]


class _SACFamily:
    """What SAC, AR-SAC and EAR-SAC add to their DDPG siblings (a mixin before them in the MRO)."""

    cfg: SACConfig
    additive_exploration = False

    def make_actor(self, spec: Bounded, network: NetworkConfig) -> TensorDictModuleBase:
        """A ``TanhNormal`` policy into ``spec``'s box.

        :func:`~torchrl_robust.modules.networks.make_stochastic_actor`, floored at ``scale_lb``.
        """
        return make_stochastic_actor(spec, network, scale_lb=self.cfg.scale_lb)

    def _sac_loss(
        self,
        actor: TensorDictModuleBase,
        critic: TensorDictModuleBase,
        adversary: TensorDictModuleBase | None,
        alpha: AlphaSchedule,
        gamma: float,
    ) -> RobustSACLoss:
        """The robust SAC loss with the config's temperature; its entropy target is ``-dim(A)`` by default."""
        cfg = self.cfg
        loss = RobustSACLoss(
            actor,
            critic,
            adversary=adversary,
            alpha=alpha,
            action_spec=action_spec_of(actor),
            loss_function="l2",  # MSE, as CleanRL's SAC, TorchRL's sota SAC config and the other families
            alpha_init=cfg.temperature_init,
            fixed_alpha=not cfg.learn_temperature,
            target_entropy="auto" if cfg.target_entropy is None else cfg.target_entropy,
            deactivate_vmap=critics_in_a_loop(cfg.vmap_critics, critic),
        )
        loss.make_value_estimator(gamma=gamma)
        return loss

    def make_losses(self, actor, critic, adversary, alpha, *, gamma):
        """The robust SAC loss (no adversary loss)."""
        return self._sac_loss(actor, critic, adversary, alpha, gamma), None

    def collection_adversary(
        self, adversary: TensorDictModuleBase | None, loss: LossModule
    ) -> TensorDictModuleBase | None:
        """The loss's: for a vertex adversary, the search on the live twins' minimum (the actor loss's)."""
        return loss.collection_adversary

    def critic_parameters(self, critic: TensorDictModuleBase, loss: LossModule | None) -> list[nn.Parameter]:
        """Both critics as the SAC loss holds them (the module's own parameters get no gradient)."""
        if not isinstance(loss, RobustSACLoss):
            raise TypeError(
                f"{type(self).__name__}'s critic optimiser needs its RobustSACLoss (make_optimisers(..., "
                f"loss=loss)): SAC trains the loss's twin critics, not the module's parameters; got {loss!r}."
            )
        return list(loss.qvalue_network_params.parameters())

    def extra_optimisers(self, loss: LossModule) -> dict[str, tuple[list[nn.Parameter], float]]:
        """The temperature's ``log_alpha`` (one per seed in a stacked job), unless it is fixed."""
        if not self.cfg.learn_temperature:
            return {}
        return {"temperature": ([loss.log_alpha], self.cfg.temperature_lr)}

    def extra_losses(self, loss: LossModule, actor_metadata: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """SAC's temperature loss on the actor loss's sample."""
        if not self.cfg.learn_temperature:
            return {}
        return {"temperature": loss.loss_temperature(actor_metadata["log_prob"])}

    def extra_metrics(self, loss: LossModule, actor_metadata: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """``temperature`` (τ, learned or fixed) and ``entropy`` (``-log π(a|s)`` of the actor loss's sample).

        The two numbers to read when SAC's return stalls: a temperature collapsing to 0 or an
        entropy far below its target (``-dim(A)`` by default) means the policy stopped exploring.
        """
        return {"temperature": loss.temperature, "entropy": -actor_metadata["log_prob"]}


@register_algorithm
class SAC(_SACFamily, DDPG):
    """Nominal SAC: no adversary, α = 0 in training; evaluated against the vertex attack like DDPG.

    Examples:
        >>> algo = SAC()
        >>> algo.label, algo.alpha_schedule(0.1).value, algo.update_schedule().players(0)
        ('SAC', 0.0, (True, False))
    """

    name = "sac"
    config_class = SACConfig
    cfg: SACConfig


@register_algorithm
class ARSAC(_SACFamily, ARDDPG):
    """AR-SAC: AR-DDPG's adversary network, trained by :class:`~torchrl_robust.ARSACAdversaryLoss`.

    Examples:
        >>> from torchrl_robust.config import ARSACConfig
        >>> algo = ARSAC(ARSACConfig(update_ratio=2, schedule="alternate"))
        >>> algo.label, [algo.update_schedule().players(t) for t in range(3)]
        ('AR-SAC (2:1, alternate)', [(False, True), (True, False), (True, False)])
    """

    name = "ar_sac"
    config_class = ARSACConfig
    cfg: ARSACConfig

    def make_losses(self, actor, critic, adversary, alpha, *, gamma):
        """The robust SAC loss (target adversary in the TD target) and the adversary's loss on its twins."""
        loss = self._sac_loss(actor, critic, adversary, alpha, gamma)
        return loss, ARSACAdversaryLoss(loss, adversary, alpha=alpha)


@register_algorithm
class EARSAC(_SACFamily, EARDDPG):
    """EAR-SAC: EAR-DDPG's vertex adversary, on ``min(Q1, Q2)``.

    The live twins' minimum in the actor loss and in collection, the target twins' in the TD target.

    Examples:
        >>> EARSAC().label, EARSAC().run_info()["search"]
        ('EAR-SAC', 'exhaustive')
    """

    name = "ear_sac"
    config_class = EARSACConfig
    cfg: EARSACConfig
