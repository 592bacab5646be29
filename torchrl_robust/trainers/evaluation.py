"""Deterministic evaluation episodes of the protagonist, alone or against an adversary."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_robust.trainers.factories import mix_transform

__all__ = ["evaluate"]


@torch.no_grad()
def evaluate(
    env: EnvBase,
    actor: TensorDictModuleBase,
    *,
    episodes: int,
    alpha: float = 0.0,
    adversary: TensorDictModuleBase | None = None,
    max_steps: int = 1_000_000,
) -> list[float]:
    """Returns the undiscounted return of each of ``episodes`` deterministic episodes.

    The env's ``ActionMixTransform`` is set to ``alpha`` for the evaluation and
    restored afterwards; with ``adversary`` the policy is ``actor`` then
    ``adversary`` (e.g. a ``VertexAdversaryModule``: the worst-case vertex attack).
    Episodes end with the env's own termination or time limit; ``max_steps`` is only
    a guard against envs without one.
    """
    transform = mix_transform(env)
    previous = transform.alpha
    transform.alpha = alpha if adversary is not None else 0.0
    policy = actor if adversary is None else TensorDictSequential(actor, adversary)
    returns = []
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(episodes):
                rollout = env.rollout(max_steps, policy, break_when_any_done=True, auto_cast_to_device=True)
                returns.append(rollout["next", "reward"].sum().item())
    finally:
        transform.alpha = previous
    return returns
