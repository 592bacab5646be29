"""Env-side components: the NR-MDP action mix and MuJoCo parameter perturbations."""

from torchrl_robust.envs.action_mix import ActionMixTransform
from torchrl_robust.envs.mujoco_params import MujocoParams, MujocoPerturbation, set_mujoco_scales
from torchrl_robust.envs.quiet import quiet_env_construction

__all__ = [
    "ActionMixTransform",
    "MujocoParams",
    "MujocoPerturbation",
    "quiet_env_construction",
    "set_mujoco_scales",
]
