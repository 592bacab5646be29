"""Env-side components: the NR-MDP action mix and MuJoCo parameter perturbations."""

from torchrl_robust.envs.action_mix import ActionMixTransform
from torchrl_robust.envs.mujoco_params import MujocoParams, MujocoPerturbation, set_mujoco_scales

__all__ = ["ActionMixTransform", "MujocoParams", "MujocoPerturbation", "set_mujoco_scales"]
