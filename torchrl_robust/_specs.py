"""Validation of the action specs the robust components rely on."""

from __future__ import annotations

import torch
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Composite, TensorSpec

__all__ = ["bounded_action_spec"]


def bounded_action_spec(spec: TensorSpec, action_key: NestedKey = "action") -> Bounded:
    """Returns the continuous, finite ``Bounded`` leaf spec for ``action_key``.

    Accepts either the leaf spec itself or a ``Composite`` (e.g. an env's
    ``full_action_spec``) holding it under ``action_key``.

    Raises:
        KeyError: a Composite without ``action_key``.
        TypeError: a spec that is not ``Bounded`` or not continuous.
        ValueError: infinite or NaN bounds, or ``low > high``.
    """
    if isinstance(spec, Composite):
        if action_key not in spec.keys(True, True):
            raise KeyError(
                f"the action spec has no entry {action_key!r} (it has "
                f"{sorted(map(str, spec.keys(True, True)))}): pass the leaf spec or set action_key."
            )
        spec = spec[action_key]
    if not isinstance(spec, Bounded):
        raise TypeError(
            f"the action spec must be a torchrl.data.Bounded box, got {type(spec).__name__}: "
            "vertex adversaries and action mixing need finite low/high bounds per dimension; "
            "wrap an unbounded env in a clipping/TanhModule setup with a Bounded spec."
        )
    if spec.domain != "continuous" or not torch.is_floating_point(spec.space.low):
        raise TypeError(
            f"the action spec must be continuous, got domain={spec.domain!r} with dtype "
            f"{spec.dtype}: action-robust mixing is defined for continuous actions only."
        )
    low, high = spec.space.low, spec.space.high
    if not (torch.isfinite(low).all() and torch.isfinite(high).all()):
        raise ValueError(
            f"the action spec has infinite bounds (low={low.tolist()}, high={high.tolist()}): "
            "the vertices of an unbounded box do not exist; give the spec finite bounds."
        )
    if (low > high).any():
        raise ValueError(f"the action spec has low > high (low={low.tolist()}, high={high.tolist()}).")
    return spec
