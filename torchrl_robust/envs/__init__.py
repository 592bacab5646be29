"""Env-side components: the NR-MDP action mix and MuJoCo parameter perturbations.

Imported on first use (``torchrl_robust._lazy``): :mod:`~torchrl_robust.envs.quiet` (which
the config's env probe uses) costs no torch import.
"""

from typing import TYPE_CHECKING

from torchrl_robust._lazy import lazy_exports

_EXPORTS = {
    "ActionMixTransform": "torchrl_robust.envs.action_mix",
    **dict.fromkeys(
        ["MujocoParams", "MujocoPerturbation", "set_mujoco_scales"], "torchrl_robust.envs.mujoco_params"
    ),
    "quiet_env_construction": "torchrl_robust.envs.quiet",
}
__all__ = [
    "ActionMixTransform",
    "MujocoParams",
    "MujocoPerturbation",
    "quiet_env_construction",
    "set_mujoco_scales",
]
__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)

if TYPE_CHECKING:
    from torchrl_robust.envs.action_mix import ActionMixTransform
    from torchrl_robust.envs.mujoco_params import MujocoParams, MujocoPerturbation, set_mujoco_scales
    from torchrl_robust.envs.quiet import quiet_env_construction
