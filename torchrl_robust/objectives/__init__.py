"""Losses: the robust DDPG and TD3 actor/critic losses and the AR adversary losses."""

from torchrl_robust.objectives.adversary import ARDDPGAdversaryLoss
from torchrl_robust.objectives.robust_ddpg import RobustDDPGLoss
from torchrl_robust.objectives.robust_td3 import ARTD3AdversaryLoss, RobustTD3Loss

__all__ = ["ARDDPGAdversaryLoss", "ARTD3AdversaryLoss", "RobustDDPGLoss", "RobustTD3Loss"]
