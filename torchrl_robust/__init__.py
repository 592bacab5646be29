"""torchrl_robust: action-robust RL (NR-MDP, AR-DDPG, EAR-DDPG) as native TorchRL components."""

from torchrl_robust.envs import ActionMixTransform, MujocoPerturbation, set_mujoco_scales
from torchrl_robust.modules import (
    SEARCH_STRATEGIES,
    AlphaSchedule,
    VertexAdversaryModule,
    check_alpha,
    mix_actions,
)
from torchrl_robust.objectives import ARDDPGAdversaryLoss, RobustDDPGLoss

__version__ = "0.1.0"

__all__ = [
    "SEARCH_STRATEGIES",
    "ARDDPGAdversaryLoss",
    "ActionMixTransform",
    "AlphaSchedule",
    "MujocoPerturbation",
    "RobustDDPGLoss",
    "VertexAdversaryModule",
    "check_alpha",
    "mix_actions",
    "set_mujoco_scales",
]
