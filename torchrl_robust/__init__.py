"""torchrl_robust: action-robust RL (the NR-MDP; AR/EAR-DDPG, -TD3 and -SAC) as native TorchRL components.

The names below are imported on first use (``torchrl_robust._lazy``), so importing the
package, or its config, does not import torch.
"""

from typing import TYPE_CHECKING

from torchrl_robust._lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    **dict.fromkeys(["ActionMixTransform", "MujocoPerturbation", "set_mujoco_scales"], "torchrl_robust.envs"),
    **dict.fromkeys(
        ["SEARCH_STRATEGIES", "AlphaSchedule", "LossCritic", "VertexAdversaryModule", "check_alpha",
         "mix_actions"],
        "torchrl_robust.modules",
    ),
    **dict.fromkeys(
        ["ARDDPGAdversaryLoss", "ARSACAdversaryLoss", "ARTD3AdversaryLoss", "RobustDDPGLoss", "RobustSACLoss",
         "RobustTD3Loss"],
        "torchrl_robust.objectives",
    ),
}  # fmt: skip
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
__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)

if TYPE_CHECKING:  # what type checkers and IDEs see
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
