"""EAR-DDPG (Kim & Shibuya, AAMAS 2026): the adversary is the critic's worst vertex, no network."""

from __future__ import annotations

from typing import Any

from tensordict.nn import TensorDictModuleBase
from torchrl.data import Bounded

from torchrl_robust.algorithms.base import RobustAlgorithm, register_algorithm
from torchrl_robust.config import EARDDPGConfig, NetworkConfig
from torchrl_robust.modules.alpha import AlphaSchedule
from torchrl_robust.modules.vertex_adversary import VertexAdversaryModule

__all__ = ["EARDDPG"]


@register_algorithm
class EARDDPG(RobustAlgorithm):
    """EAR-DDPG: a :class:`~torchrl_robust.VertexAdversaryModule` on the critic, at the training α.

    Examples:
        >>> EARDDPG().label, EARDDPG().run_info()["search"]
        ('EAR-DDPG', 'exhaustive')
    """

    name = "ear_ddpg"
    config_class = EARDDPGConfig
    cfg: EARDDPGConfig

    def run_info(self, adversary: TensorDictModuleBase | None = None) -> dict[str, Any]:
        """The search; with the built adversary, the strategy it actually runs (``auto`` resolved)."""
        search = (
            adversary.resolved_search
            if isinstance(adversary, VertexAdversaryModule)
            else str(self.cfg.search)
        )
        return {**super().run_info(), "search": search}

    def make_adversary(
        self, *, critic: TensorDictModuleBase, spec: Bounded, network: NetworkConfig, alpha: AlphaSchedule
    ) -> VertexAdversaryModule:
        """The vertex search on ``critic``, reading the shared α."""
        return VertexAdversaryModule(
            critic, spec, alpha=alpha, search=str(self.cfg.search), max_vertices=self.cfg.max_vertices
        )
