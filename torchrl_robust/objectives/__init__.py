"""Losses: the robust DDPG, TD3 and SAC actor/critic losses, the AR adversary losses, the target update."""

from torchrl_robust.objectives.adversary import ARDDPGAdversaryLoss
from torchrl_robust.objectives.robust_ddpg import RobustDDPGLoss
from torchrl_robust.objectives.robust_sac import ARSACAdversaryLoss, RobustSACLoss
from torchrl_robust.objectives.robust_td3 import ARTD3AdversaryLoss, RobustTD3Loss
from torchrl_robust.objectives.target_update import ForeachSoftUpdate

__all__ = [
    "ARDDPGAdversaryLoss",
    "ARSACAdversaryLoss",
    "ARTD3AdversaryLoss",
    "ForeachSoftUpdate",
    "RobustDDPGLoss",
    "RobustSACLoss",
    "RobustTD3Loss",
]
