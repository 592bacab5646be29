"""The TD3 family: TD3, AR-TD3 and EAR-TD3 (twin critics, clipped double-Q, target smoothing, delayed actor).

Each is its DDPG-based sibling (:class:`~torchrl_robust.algorithms.DDPG`,
:class:`~torchrl_robust.algorithms.ARDDPG`, :class:`~torchrl_robust.algorithms.EARDDPG`:
same adversary, α schedule, labels' ratio/schedule) with TD3's loss, a delayed update
schedule and the twin critics as the critic optimiser's parameters.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.objectives import LossModule

from torchrl_robust.algorithms.ar_ddpg import ARDDPG
from torchrl_robust.algorithms.base import critics_in_a_loop, register_algorithm
from torchrl_robust.algorithms.ddpg import DDPG
from torchrl_robust.algorithms.ear_ddpg import EARDDPG
from torchrl_robust.algorithms.schedule import UpdateSchedule
from torchrl_robust.config import ARTD3Config, EARTD3Config, TD3Config
from torchrl_robust.modules.alpha import AlphaSchedule
from torchrl_robust.objectives import ARTD3AdversaryLoss, RobustTD3Loss
from torchrl_robust.objectives.robust_td3 import action_spec_of

__all__ = ["ARTD3", "EARTD3", "TD3", "DelayedUpdateSchedule"]


@dataclass(frozen=True)
class DelayedUpdateSchedule(UpdateSchedule):
    """TD3's delay on top of an :class:`UpdateSchedule`: the players and targets every ``policy_delay`` steps.

    As TorchRL's sota TD3 and Fujimoto's code: the critic updates at every step; after
    every ``policy_delay``-th one (steps ``d-1, 2d-1, …``, so the critic has taken
    ``d`` steps first) the players update as the wrapped schedule says for policy step
    ``step // d``, and the target networks are soft-updated.

    Examples:
        >>> s = DelayedUpdateSchedule(has_adversary=True, update_ratio=2, schedule="extra", policy_delay=2)
        >>> [s.players(t) for t in range(6)]
        [(False, False), (True, True), (False, False), (True, False), (False, False), (True, True)]
        >>> [s.update_targets(t) for t in range(4)]
        [False, True, False, True]
    """

    policy_delay: int = 1

    def __post_init__(self) -> None:
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay={self.policy_delay} must be >= 1 (critic steps per actor step).")

    @classmethod
    def delaying(cls, schedule: UpdateSchedule, policy_delay: int) -> DelayedUpdateSchedule:
        """``schedule`` with the delay (its own fields kept)."""
        return cls(**dataclasses.asdict(schedule), policy_delay=policy_delay)

    def players(self, step: int) -> tuple[bool, bool]:
        """``(update_protagonist, update_adversary)``: the wrapped schedule's, on the delayed steps only."""
        if not self.update_targets(step):
            return False, False
        return super().players(step // self.policy_delay)

    def update_targets(self, step: int) -> bool:
        """On the delayed steps, with the actor (TD3's delayed target updates)."""
        return (step + 1) % self.policy_delay == 0


class _TD3Family:
    """What TD3, AR-TD3 and EAR-TD3 add to their DDPG siblings (a mixin before them in the MRO)."""

    cfg: TD3Config

    def _td3_loss(
        self,
        actor: TensorDictModuleBase,
        critic: TensorDictModuleBase,
        adversary: TensorDictModuleBase | None,
        alpha: AlphaSchedule,
        gamma: float,
    ) -> RobustTD3Loss:
        """The twin-critic loss, its smoothing noise scaled to the actor's action box."""
        spec = action_spec_of(actor)
        # box units -> action units per dimension: TD3's 0.2/0.5 on [-1, 1], Fujimoto's
        # `value * max_action` on [-m, m], and the half-width on an asymmetric box
        half_width = (spec.space.high - spec.space.low) / 2
        loss = RobustTD3Loss(
            actor,
            critic,
            adversary=adversary,
            alpha=alpha,
            action_spec=spec,
            policy_noise=self.cfg.policy_noise * half_width,
            noise_clip=self.cfg.noise_clip * half_width,
            loss_function="l2",  # Fujimoto's MSE (and TorchRL's sota TD3 config), as the DDPG losses
            deactivate_vmap=critics_in_a_loop(self.cfg.vmap_critics, critic),
            # the trainers log no actor Q: in a loop, Q2 is not run for the actor step's metadata
            actor_values_of_all_critics=False,
        )
        loss.make_value_estimator(gamma=gamma)
        return loss

    def make_losses(self, actor, critic, adversary, alpha, *, gamma):
        """The robust TD3 loss (no adversary loss)."""
        return self._td3_loss(actor, critic, adversary, alpha, gamma), None

    def update_schedule(self) -> UpdateSchedule:
        """The sibling's schedule, delayed by ``policy_delay`` (targets updated with the actor)."""
        return DelayedUpdateSchedule.delaying(super().update_schedule(), self.cfg.policy_delay)

    def critic_parameters(self, critic: TensorDictModuleBase, loss: LossModule | None) -> list[nn.Parameter]:
        """Both critics as the TD3 loss holds them (the module's own parameters get no gradient)."""
        if not isinstance(loss, RobustTD3Loss):
            raise TypeError(
                f"{type(self).__name__}'s critic optimiser needs its RobustTD3Loss (make_optimisers(..., "
                f"loss=loss)): TD3 trains the loss's twin critics, not the module's parameters; got {loss!r}."
            )
        return list(loss.qvalue_network_params.parameters())


@register_algorithm
class TD3(_TD3Family, DDPG):
    """Nominal TD3: no adversary, α = 0 in training; evaluated against the vertex attack like DDPG.

    Examples:
        >>> algo = TD3()
        >>> algo.label, algo.alpha_schedule(0.1).value, algo.update_schedule().players(0)
        ('TD3', 0.0, (False, False))
    """

    name = "td3"
    config_class = TD3Config
    cfg: TD3Config


@register_algorithm
class ARTD3(_TD3Family, ARDDPG):
    """AR-TD3: AR-DDPG's adversary network, trained by :class:`~torchrl_robust.ARTD3AdversaryLoss` on Q1.

    Examples:
        >>> from torchrl_robust.config import ARTD3Config
        >>> algo = ARTD3(ARTD3Config(update_ratio=1))
        >>> algo.label, [algo.update_schedule().players(t) for t in range(2)]
        ('AR-TD3 (1:1)', [(False, False), (True, True)])
    """

    name = "ar_td3"
    config_class = ARTD3Config
    cfg: ARTD3Config

    def make_losses(self, actor, critic, adversary, alpha, *, gamma):
        """The robust TD3 loss (target adversary in the TD target) and the adversary's loss on its Q1."""
        loss = self._td3_loss(actor, critic, adversary, alpha, gamma)
        return loss, ARTD3AdversaryLoss(loss, adversary, alpha=alpha)


@register_algorithm
class EARTD3(_TD3Family, EARDDPG):
    """EAR-TD3: EAR-DDPG's vertex adversary, on ``min(Q1', Q2')`` in the TD target and Q1 elsewhere.

    The collector's search runs on the critic module, which the loss ties to Q1.

    Examples:
        >>> EARTD3().label, EARTD3().run_info()["search"]
        ('EAR-TD3', 'exhaustive')
    """

    name = "ear_td3"
    config_class = EARTD3Config
    cfg: EARTD3Config
