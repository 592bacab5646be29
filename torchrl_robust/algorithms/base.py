"""The algorithm object: what differs between DDPG, AR-DDPG and EAR-DDPG, in one place each.

Everything else (envs, networks, buffer, collector, the loop, evaluation) is shared, so
the trainer and the evaluation ask the run's :class:`Algorithm` instead of switching on
its name. A new algorithm is a subclass registered with :func:`register_algorithm`, a
schema in :mod:`torchrl_robust.config` and a file in ``conf/algo/``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import torch
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Bounded
from torchrl.objectives import LossModule

from torchrl_robust.algorithms.schedule import UpdateSchedule
from torchrl_robust.config import AlgoConfig, NetworkConfig, RobustAlgoConfig
from torchrl_robust.modules import networks
from torchrl_robust.modules.alpha import AlphaSchedule
from torchrl_robust.objectives import RobustDDPGLoss

__all__ = [
    "ALGORITHMS",
    "RUN_INFO_KEYS",
    "Algorithm",
    "RobustAlgorithm",
    "algorithm_class",
    "critics_in_a_loop",
    "make_algorithm",
    "register_algorithm",
]

#: the run-info keys every result.json / grid.json carries (None where an algorithm has no such knob)
RUN_INFO_KEYS = ("update_ratio", "schedule", "search")


class Algorithm:
    """One algorithm's adversary, losses, α schedule, update schedule and display label.

    Args:
        cfg: the algorithm's config (an instance of :attr:`config_class`); ``None``
            takes the schema's defaults.

    Examples:
        >>> from torchrl_robust.algorithms import make_algorithm
        >>> from torchrl_robust.config import ARDDPGConfig
        >>> algo = make_algorithm(ARDDPGConfig(update_ratio=10))
        >>> algo.label, algo.update_schedule().players(0)
        ('AR-DDPG (10:1)', (True, True))
        >>> algo.alpha_schedule(0.1).value
        0.1
    """

    #: the registered name, ``algo.name`` (``"ear_ddpg"``)
    name: ClassVar[str]
    #: the algorithm's schema in :mod:`torchrl_robust.config`, the ``algo`` group's node; it names the
    #: algorithm (``display_name``, ``label_of``), so records are labelled without this object
    config_class: ClassVar[type[AlgoConfig]]
    #: the name in tables and plots (``"EAR-DDPG"``), the schema's; :attr:`label` adds the configuration
    display_name: ClassVar[str]
    #: whether make_adversary returns a network with its own optimiser and loss
    learned_adversary: ClassVar[bool] = False
    #: whether collection adds the ``exploration`` group's noise (SAC samples its own policy instead)
    additive_exploration: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if (
            "config_class" in cls.__dict__
        ):  # the schema names the algorithm (its name where it has no display name)
            cls.display_name = cls.config_class.display_name or cls.name

    def __init__(self, cfg: AlgoConfig | None = None) -> None:
        cfg = self.config_class() if cfg is None else cfg
        if not isinstance(cfg, self.config_class):
            raise TypeError(
                f"{type(self).__name__} needs a {self.config_class.__name__}, got {type(cfg).__name__}."
            )
        self.cfg = cfg

    # ------------------------------------------------------------------ description
    @classmethod
    def label_of(cls, info: Mapping[str, Any]) -> str:
        """The display label of a run from its ``result.json`` / ``grid.json`` run info (the schema's)."""
        return cls.config_class.label_of(info)

    @property
    def label(self) -> str:
        """The display label, e.g. ``"AR-DDPG (10:1)"`` (never pools two configurations)."""
        return self.label_of(self.run_info())

    def run_info(self, adversary: TensorDictModuleBase | None = None) -> dict[str, Any]:
        """The algorithm's knobs for ``result.json`` / ``grid.json`` (every key of :data:`RUN_INFO_KEYS`)."""
        return dict.fromkeys(RUN_INFO_KEYS)

    # ------------------------------------------------------------------ building
    def alpha_schedule(self, alpha: float) -> AlphaSchedule:
        """The training α's owner, shared by the env transform, the losses and the adversary."""
        return AlphaSchedule(alpha)

    def make_actor(self, spec: Bounded, network: NetworkConfig) -> TensorDictModuleBase:
        """The protagonist: a deterministic policy into ``spec``'s box.

        :func:`~torchrl_robust.modules.networks.make_actor`; the SAC family's is stochastic.
        """
        return networks.make_actor(spec, network)

    def make_adversary(
        self, *, critic: TensorDictModuleBase, spec: Bounded, network: NetworkConfig, alpha: AlphaSchedule
    ) -> TensorDictModuleBase | None:
        """The training adversary the collector policy appends to the actor (``None``: none)."""
        return None

    def collection_adversary(
        self, adversary: TensorDictModuleBase | None, loss: LossModule
    ) -> TensorDictModuleBase | None:
        """What the collector runs after the actor, once the losses exist (default: ``adversary``)."""
        return adversary

    def make_losses(
        self,
        actor: TensorDictModuleBase,
        critic: TensorDictModuleBase,
        adversary: TensorDictModuleBase | None,
        alpha: AlphaSchedule,
        *,
        gamma: float,
    ) -> tuple[RobustDDPGLoss, LossModule | None]:
        """The protagonist-and-critic loss and, for a learned adversary, the adversary's loss."""
        loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=alpha, delay_actor=True)
        loss.make_value_estimator(gamma=gamma)
        return loss, None

    def update_schedule(self) -> UpdateSchedule:
        """Which players take a gradient step at each update (the critic always does)."""
        return UpdateSchedule(has_adversary=False)

    def critic_parameters(self, critic: TensorDictModuleBase, loss: LossModule | None) -> list[nn.Parameter]:
        """What the critic's optimiser steps: the critic module's parameters (the loss trains those)."""
        return list(critic.parameters())

    def extra_optimisers(self, loss: LossModule) -> dict[str, tuple[list[nn.Parameter], float]]:
        """Parameters stepped with the protagonist, by optimiser name, with their learning rates.

        SAC's temperature: ``{"temperature": ([log_alpha], lr)}``; none for the others.
        """
        return {}

    def extra_losses(self, loss: LossModule, actor_metadata: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """The losses of :meth:`extra_optimisers`' parameters (same names), from the actor loss's metadata."""
        return {}

    def extra_metrics(self, loss: LossModule, actor_metadata: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """Detached values logged as ``train/<name>`` at each protagonist update (none by default).

        SAC's: the temperature ``τ`` and the policy's entropy estimate ``-log π(a|s)``. A value
        is a scalar, one per seed (``[S]``) or one per sample; the trainer averages it as a loss.
        """
        return {}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.cfg})"


class RobustAlgorithm(Algorithm):
    """An action-robust algorithm: trains at ``alpha``, optionally with the EAR author's curriculum."""

    cfg: RobustAlgoConfig

    def alpha_schedule(self, alpha: float) -> AlphaSchedule:
        """α constant, or ``min(alpha, curriculum_step · ⌊frames / curriculum_every⌋)``."""
        if not self.cfg.alpha_curriculum:
            return AlphaSchedule(alpha)
        return AlphaSchedule(alpha, step_size=self.cfg.curriculum_step, every=self.cfg.curriculum_every)


#: The registry: ``name`` -> algorithm class, filled by :func:`register_algorithm`.
#:
#: :meta hide-value:
ALGORITHMS: dict[str, type[Algorithm]] = {}


def register_algorithm(cls: type[Algorithm]) -> type[Algorithm]:
    """Class decorator: makes ``algo=<cls.name>`` build ``cls``."""
    if cls.name in ALGORITHMS and ALGORITHMS[cls.name] is not cls:
        raise ValueError(f"an algorithm named {cls.name!r} is already registered ({ALGORITHMS[cls.name]}).")
    ALGORITHMS[cls.name] = cls
    return cls


def algorithm_class(name: str) -> type[Algorithm]:
    """The registered class for ``name``; a clear error listing the names otherwise."""
    try:
        return ALGORITHMS[str(name)]
    except KeyError:
        raise ValueError(f"algo.name={name!r} is not one of {sorted(ALGORITHMS)}.") from None


def critics_in_a_loop(vmap_critics: bool | None, critic: nn.Module) -> bool:
    """TorchRL's ``deactivate_vmap`` for a twin-critic loss: ``not vmap_critics``, or by the critic's device.

    ``None`` picks the loop everywhere but on CUDA: on a CPU thread, ``torch.vmap`` over two
    256-256 critics costs more than two plain calls (its batched matmuls and the functorch
    dispatch), while a GPU runs the batched call as one kernel.

    Examples:
        >>> critics_in_a_loop(None, nn.Linear(2, 1)), critics_in_a_loop(True, nn.Linear(2, 1))
        (True, False)
    """
    if vmap_critics is not None:
        return not vmap_critics
    device = next(critic.parameters()).device
    return device.type != "cuda"


def make_algorithm(cfg: AlgoConfig) -> Algorithm:
    """The algorithm object for a config (``cfg.algo`` of a :class:`~torchrl_robust.config.Config`)."""
    return algorithm_class(cfg.name)(cfg)
