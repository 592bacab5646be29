"""The NR-MDP action mix: the one place the formula ``(1-α)·a + α·ā`` lives."""

from __future__ import annotations

from numbers import Real

import torch

from torchrl_robust._checks import check_alpha  # torch-free, so the config can call it

__all__ = ["check_alpha", "mix_actions"]


def mix_actions(
    action: torch.Tensor, adversary_action: torch.Tensor, alpha: float | torch.Tensor
) -> torch.Tensor:
    """Returns the NR-MDP mixed action ``(1 - alpha) * action + alpha * adversary_action``.

    Every component of the library (the env transform, both losses and the
    evaluation code) calls this function, so the executed action and the action
    the critic is trained on can never drift apart.

    Args:
        action: the protagonist's action.
        adversary_action: the adversary's action, broadcastable to ``action``.
        alpha: the mixing coefficient in ``[0, 1]``.

    Returns:
        The mixed action. Gradients flow to both inputs.

    Examples:
        >>> import torch
        >>> mix_actions(torch.tensor([1.0, -1.0]), torch.tensor([-1.0, -1.0]), 0.25)
        tensor([ 0.5000, -1.0000])
    """
    if isinstance(alpha, Real):
        check_alpha(alpha)
    elif isinstance(alpha, torch.Tensor) and not torch.compiler.is_compiling():
        # a tensor α (e.g. one per batch entry) is checked too: a value outside [0, 1] leaves the box
        if not bool(((alpha >= 0) & (alpha <= 1)).all()):
            raise ValueError(
                f"alpha={alpha!r} has values outside [0, 1]: the mix (1-alpha)·action + alpha·adversary "
                "would leave the action box; pass values between 0 and 1."
            )
    return (1 - alpha) * action + alpha * adversary_action
