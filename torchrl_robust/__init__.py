"""torchrl_robust: action-robust RL (the NR-MDP; AR/EAR-DDPG, -TD3 and -SAC) as native TorchRL components."""

from torchrl_robust.envs import ActionMixTransform, MujocoPerturbation, set_mujoco_scales
from torchrl_robust.modules import (
    SEARCH_STRATEGIES,
    AlphaSchedule,
    LossCritic,
    VertexAdversaryModule,
    check_alpha,
    mix_actions,
)
from torchrl_robust.objectives import (
    ARDDPGAdversaryLoss,
    ARSACAdversaryLoss,
    ARTD3AdversaryLoss,
    RobustDDPGLoss,
    RobustSACLoss,
    RobustTD3Loss,
)

__version__ = "0.1.0"

__all__ = [
    "SEARCH_STRATEGIES",
    "ARDDPGAdversaryLoss",
    "ARSACAdversaryLoss",
    "ARTD3AdversaryLoss",
    "ActionMixTransform",
    "AlphaSchedule",
    "LossCritic",
    "MujocoPerturbation",
    "RobustDDPGLoss",
    "RobustSACLoss",
    "RobustTD3Loss",
    "VertexAdversaryModule",
    "check_alpha",
    "mix_actions",
    "set_mujoco_scales",
]
