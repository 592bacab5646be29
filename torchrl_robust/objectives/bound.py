"""Module copies bound for good to a loss's gradient-free parameters: a forward without a swap.

TorchRL's losses run their networks functionally: ``params.to_module(network)`` swaps a parameter
set in for the call and back out after. On a CPU thread the swap and restore cost about as much
as a 256-256 MLP's forward at batch 256, and an update makes several (the target actor, the
target and the detached critics). For the sets that carry no gradient (the target networks, the
detached views of the live ones), a copy of the network can hold the set's tensors instead: it
reads the storage the optimiser and the target update write in place, so each call is a plain
forward with the same operations on the same numbers (the losses' outputs stay TorchRL's to the
bit). The live parameters, which must carry gradients to the stacked leaves, are still swapped.
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Iterator

import torch
from tensordict import TensorDictBase
from torch import nn

__all__ = ["bound_copies", "bound_or_swapped", "stacked_values"]


def bound_copies(
    loss: nn.Module, name: str, network: nn.Module, params: TensorDictBase, *, per_entry: bool = False
) -> tuple[nn.Module, ...] | None:
    """Copies of ``network`` holding ``params``' tensors (detached), cached on ``loss`` under ``name``.

    Args:
        loss: the loss that owns ``params`` (the cache lives in its ``__dict__``, outside its
            state dict and module tree).
        name: the cache entry (``"target_critics"``).
        network: the module the loss runs functionally.
        params: the parameter set, read without gradient.

    Keyword Args:
        per_entry: one copy per entry of ``params``' first dimension (TD3's and SAC's stacked
            critics), else one copy.

    Returns:
        The copies, rebuilt whenever ``params``' storage is not the one they hold (``loss.to``,
        a dtype change, a deep copy of the loss); ``None`` while ``torch.compile`` traces (the
        caller then swaps, which dynamo follows).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> net = torch.nn.Linear(2, 1)
        >>> params = TensorDict.from_module(net).detach().clone()
        >>> owner = torch.nn.Module()
        >>> (bound,) = bound_copies(owner, "target", net, params)
        >>> with torch.no_grad():
        ...     _ = params["weight"].add_(1.0)  # an in-place target update shows through
        >>> again = bound_copies(owner, "target", net, params)[0]
        >>> torch.equal(bound.weight, params["weight"]), bound is again
        (True, True)
    """
    if torch.compiler.is_compiling():
        return None
    leaf = next(iter(params.values(True, True)))
    cache = loss.__dict__.setdefault("_bound_copies", {})
    storage, copies = cache.get(name, (None, ()))
    if storage != leaf.data_ptr():
        detached = params.detach()
        copies = []
        for entry in detached.unbind(0) if per_entry else (detached,):
            module = copy.deepcopy(network)
            entry.to_module(module)  # not a context: the copy keeps these tensors (as its Parameters)
            module.requires_grad_(False)  # no weight gradients: the storage is the loss's, read only
            copies.append(module)
        storage, copies = leaf.data_ptr(), tuple(copies)
        cache[name] = (storage, copies)
    return copies


@contextlib.contextmanager
def bound_or_swapped(
    loss: nn.Module, name: str, network: nn.Module, params: TensorDictBase
) -> Iterator[nn.Module]:
    """A module computing with ``params`` (no gradient to them): the bound copy, or ``network`` swapped.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> net, owner = torch.nn.Linear(2, 1), torch.nn.Module()
        >>> params = TensorDict.from_module(net).detach().clone().zero_()
        >>> with bound_or_swapped(owner, "zeros", net, params) as module:
        ...     module(torch.ones(1, 2))
        tensor([[0.]])
    """
    copies = bound_copies(loss, name, network, params)
    if copies is None:
        with params.to_module(network, preserve_module_state=False):
            yield network
    else:
        yield copies[0]


def stacked_values(
    network: nn.Module,
    tensordict: TensorDictBase,
    key: str | tuple[str, ...],
    params: TensorDictBase,
    copies: tuple[nn.Module, ...] | None = None,
) -> torch.Tensor:
    """``key`` as each entry of ``params`` computes it at ``tensordict``, stacked on a new first dimension.

    ``copies`` (from :func:`bound_copies` with ``per_entry=True``) run as they are; without them
    each entry is swapped into ``network`` in turn (the live critics, whose gradients must reach
    the stacked leaves). Either way each entry runs the ops TorchRL's loop (``deactivate_vmap``)
    runs, on the same inputs, without stacking the other output keys.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> net = TensorDictModule(torch.nn.Linear(2, 1), ["x"], ["y"])
        >>> twins = torch.stack([TensorDict.from_module(net).detach().clone() for _ in range(2)])
        >>> stacked_values(net, TensorDict({"x": torch.ones(3, 2)}, [3]), "y", twins).shape
        torch.Size([2, 3, 1])
    """
    if copies is not None:
        return torch.stack([module(tensordict.copy()).get(key) for module in copies])
    values = []
    for entry in params.unbind(0):
        with entry.to_module(network, preserve_module_state=False):
            values.append(network(tensordict.copy()).get(key))
    return torch.stack(values)
