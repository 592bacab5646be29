"""Env-side components."""

from torchrl_robust.envs.action_mix import ActionMixTransform

__all__ = ["ActionMixTransform"]
