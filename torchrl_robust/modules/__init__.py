"""Policy-side modules: the action mix and the vertex adversary."""

from torchrl_robust.modules.mixing import check_alpha, mix_actions
from torchrl_robust.modules.vertex_adversary import SEARCH_STRATEGIES, VertexAdversaryModule

__all__ = ["SEARCH_STRATEGIES", "VertexAdversaryModule", "check_alpha", "mix_actions"]
