"""Losses: the robust DDPG actor/critic loss and the AR-DDPG adversary loss."""

from torchrl_robust.objectives.adversary import ARDDPGAdversaryLoss
from torchrl_robust.objectives.robust_ddpg import RobustDDPGLoss

__all__ = ["ARDDPGAdversaryLoss", "RobustDDPGLoss"]
