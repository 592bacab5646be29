"""Argument checks that need no torch: the config validates a command line with them before importing it.

:func:`check_alpha` is public as :func:`torchrl_robust.check_alpha` and
:func:`torchrl_robust.modules.mixing.check_alpha`.
"""

from __future__ import annotations

import math
import sys
from numbers import Real
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

__all__ = ["check_alpha"]


def _is_torch_tensor(value: Any) -> bool:
    # a tensor can only exist once torch is imported: no import here
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(value, torch.Tensor)


def check_alpha(alpha: float | torch.Tensor, name: str = "alpha") -> float | torch.Tensor:
    """Validates a mixing coefficient and returns it unchanged.

    Args:
        alpha: the mixing coefficient, a Python number or a 0-dim tensor.
        name: the argument name quoted in the error message.

    Raises:
        ValueError: if ``alpha`` is not a finite number in ``[0, 1]``.

    Examples:
        >>> check_alpha(0.1)
        0.1
        >>> check_alpha(1.5)
        Traceback (most recent call last):
            ...
        ValueError: alpha=1.5 is outside [0, 1]: ...
    """
    if _is_torch_tensor(alpha) and alpha.numel() == 1:
        value = float(alpha)
    elif isinstance(alpha, Real) and not isinstance(alpha, bool):
        value = float(alpha)
    else:
        value = None
    if value is None or math.isnan(value) or not 0.0 <= value <= 1.0:
        raise ValueError(
            f"{name}={alpha!r} is outside [0, 1]: the NR-MDP executes (1-{name})·action + "
            f"{name}·adversary_action, so pass a number between 0 (no adversary) and 1 "
            "(the adversary acts alone)."
        )
    return alpha


# documented, and imported by users, as torchrl_robust.modules.mixing.check_alpha (numpy's set_module)
check_alpha.__module__ = "torchrl_robust.modules.mixing"
