"""torchrl_robust: action-robust RL (NR-MDP; AR/EAR-DDPG, AR/EAR-TD3) as native TorchRL components."""

from torchrl_robust.envs import ActionMixTransform, MujocoPerturbation, set_mujoco_scales
from torchrl_robust.modules import (
    SEARCH_STRATEGIES,
    AlphaSchedule,
    LossCritic,
    VertexAdversaryModule,
    check_alpha,
    mix_actions,
)
from torchrl_robust.objectives import ARDDPGAdversaryLoss, ARTD3AdversaryLoss, RobustDDPGLoss, RobustTD3Loss

__version__ = "0.1.0"

__all__ = [
    "SEARCH_STRATEGIES",
    "ARDDPGAdversaryLoss",
    "ARTD3AdversaryLoss",
    "ActionMixTransform",
    "AlphaSchedule",
    "LossCritic",
    "MujocoPerturbation",
    "RobustDDPGLoss",
    "RobustTD3Loss",
    "VertexAdversaryModule",
    "check_alpha",
    "mix_actions",
    "set_mujoco_scales",
]
