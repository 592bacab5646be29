"""Policy-side modules: the action mix and the vertex adversary."""

from torchrl_robust.modules.alpha import AlphaSchedule, as_alpha_schedule
from torchrl_robust.modules.loss_critic import LossCritic
from torchrl_robust.modules.mixing import check_alpha, mix_actions
from torchrl_robust.modules.vertex_adversary import SEARCH_STRATEGIES, VertexAdversaryModule

__all__ = [
    "SEARCH_STRATEGIES",
    "AlphaSchedule",
    "LossCritic",
    "VertexAdversaryModule",
    "as_alpha_schedule",
    "check_alpha",
    "mix_actions",
]
