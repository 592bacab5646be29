"""S independent copies of a network in one module: the seed dimension of seed-vectorised training.

Robust-RL claims need many seeds, and at small networks one seed's update is mostly per-call
overhead (Python, TensorDict bookkeeping, kernel launches), paid once per seed per step. Both
classes here stack the parameters of ``S`` already-built networks along a leading dimension, so
that a loss, an optimiser step or a vertex search over ``S`` seeds costs one call instead of
``S``. Inputs and outputs carry the seed dimension first: seed ``i`` sees only entry ``i``.

- :class:`StackedMLP`: ``S`` MLPs (``Linear`` / ``LayerNorm`` / activation layers, as
  TorchRL's ``MLP``) as batched matrix products, one ``baddbmm`` per layer. No ``vmap``: the
  per-call cost is one MLP's, which is what makes small networks cheap (measured on this
  2-core CPU, 64-64 DDPG update, batch 128: vmap's per-call overhead alone doubled a
  one-seed update). :func:`stack_modules` swaps these in for the MLPs of an actor or critic
  and keeps the TensorDict wrappers (``TanhModule`` bounds, ``ValueOperator`` keys) as they are.
- :class:`SeedEnsemble`: any TensorDict module, run with one :func:`torch.vmap` call (the
  generic fallback for layers ``StackedMLP`` does not know).

Unlike :class:`tensordict.nn.EnsembleModule` (same ``vmap`` + ``to_module`` idea), the copies
are the given modules' own parameters, not re-initialised ones, so seed ``i`` of an ensemble
starts exactly where a single-seed run with that seed starts; and the template module is not
registered, so ``parameters()`` yields the stacked copies only (an optimiser or a TorchRL loss
built on the ensemble trains nothing unused).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictParams
from torch import nn

__all__ = ["SeedEnsemble", "StackedMLP", "num_seeds_of", "stack_modules", "unstack_module"]


class _StackedLinear(nn.Module):
    """``S`` ``nn.Linear`` layers: ``x[i] @ weight[i].T + bias[i]`` in one ``baddbmm``."""

    def __init__(self, layers: Sequence[nn.Linear]) -> None:
        super().__init__()
        self.in_features, self.out_features = layers[0].in_features, layers[0].out_features
        self.weight = nn.Parameter(torch.stack([m.weight.detach() for m in layers]).clone())
        has_bias = layers[0].bias is not None
        self.bias = nn.Parameter(torch.stack([m.bias.detach() for m in layers]).clone()) if has_bias else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        weight = self.weight.transpose(-1, -2)
        if self.bias is None:
            return torch.bmm(x, weight)
        return torch.baddbmm(self.bias.unsqueeze(-2), x, weight)


class _StackedLayerNorm(nn.Module):
    """``S`` ``nn.LayerNorm`` layers over the last dimension: normalise, then each seed's affine."""

    def __init__(self, layers: Sequence[nn.LayerNorm]) -> None:
        super().__init__()
        first = layers[0]
        if len(first.normalized_shape) != 1:
            raise ValueError(
                f"StackedMLP stacks LayerNorms over the last dimension only (got normalized_shape="
                f"{tuple(first.normalized_shape)}); use SeedEnsemble for this network."
            )
        self.normalized_shape, self.eps = tuple(first.normalized_shape), first.eps
        self.weight = self.bias = None
        if first.weight is not None:
            self.weight = nn.Parameter(torch.stack([m.weight.detach() for m in layers]).clone())
        if first.bias is not None:
            self.bias = nn.Parameter(torch.stack([m.bias.detach() for m in layers]).clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = nn.functional.layer_norm(x, self.normalized_shape, eps=self.eps)
        if self.weight is not None:
            x = x * self.weight.unsqueeze(-2)
        if self.bias is not None:
            x = x + self.bias.unsqueeze(-2)
        return x


class StackedMLP(nn.Module):
    """``S`` MLPs of one architecture as one module of batched matrix products.

    Args:
        members: ``S >= 1`` ``nn.Sequential`` networks (e.g. TorchRL ``MLP`` networks) whose layers
            are ``nn.Linear``, ``nn.LayerNorm`` (over the last dimension) or parameter-free
            modules (activations, applied as they are). Lazy layers must be materialised.

    ``forward(x)`` takes ``x`` of shape ``(S, *batch, in_features)`` and returns
    ``(S, *batch, out_features)``; seed ``i``'s rows go through member ``i`` only.

    Examples:
        >>> import torch
        >>> from torchrl.modules import MLP
        >>> nets = [MLP(in_features=4, out_features=2, num_cells=[8]) for _ in range(3)]
        >>> stacked = StackedMLP(nets)
        >>> x = torch.randn(3, 5, 4)
        >>> torch.allclose(stacked(x)[2], nets[2](x[2]), atol=1e-6)
        True
    """

    def __init__(self, members: Sequence[nn.Module]) -> None:
        super().__init__()
        members = list(members)
        if not members:
            raise ValueError("StackedMLP needs at least one member network (got an empty list).")
        layers: list[nn.Module] = []
        for i, group in enumerate(zip(*(list(m.children()) for m in members), strict=True)):
            first = group[0]
            if any(type(g) is not type(first) for g in group):
                kinds = [type(g).__name__ for g in group]
                raise ValueError(f"layer {i} differs in type between the members: {kinds}.")
            if isinstance(first, nn.modules.lazy.LazyModuleMixin) and first.has_uninitialized_params():
                raise ValueError(
                    f"layer {i} ({type(first).__name__}) is not materialised: run each member once on an "
                    "input before stacking them."
                )
            if isinstance(first, nn.Linear):
                layers.append(_StackedLinear(group))
            elif isinstance(first, nn.LayerNorm):
                layers.append(_StackedLayerNorm(group))
            elif next(first.parameters(), None) is None and next(first.buffers(), None) is None:
                layers.append(copy.deepcopy(first))  # an activation: the same for every seed
            else:
                raise ValueError(
                    f"StackedMLP cannot stack layer {i} ({type(first).__name__}); stack the whole module "
                    "with SeedEnsemble (torch.vmap) instead."
                )
        self.layers = nn.ModuleList(layers)
        self.num_seeds = len(members)
        self.__dict__["_member_template"] = copy.deepcopy(members[0])

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Applies member ``i`` to ``x[i]`` for every ``i`` (several inputs are concatenated, as ``MLP``)."""
        x = inputs[0] if len(inputs) == 1 else torch.cat(inputs, -1)
        if x.ndim < 2 or x.shape[0] != self.num_seeds:
            raise ValueError(
                f"StackedMLP of {self.num_seeds} seeds got an input of shape {list(x.shape)}: its leading "
                f"dimension must be the seed dimension ({self.num_seeds})."
            )
        batch = x.shape[1:-1]
        x = x.reshape(self.num_seeds, -1, x.shape[-1])
        for layer in self.layers:
            x = layer(x)
        return x.reshape(self.num_seeds, *batch, x.shape[-1])

    def member(self, index: int) -> nn.Module:
        """Member ``index`` as an ordinary network (a copy: training the stack leaves it alone)."""
        module = copy.deepcopy(self._member_template)
        with torch.no_grad():
            for stacked, layer in zip(self.layers, module.children(), strict=True):
                for name, param in stacked.named_parameters(recurse=False):
                    getattr(layer, name).copy_(param[index])
        return module

    def _apply(self, fn, *args, **kwargs):
        self._member_template._apply(fn, *args, **kwargs)
        return super()._apply(fn, *args, **kwargs)

    def extra_repr(self) -> str:
        """The seed count, in ``repr``."""
        return f"num_seeds={self.num_seeds}"


class SeedEnsemble(TensorDictModuleBase):
    """Runs ``S`` copies of a TensorDict module, each with its own parameters, on ``S`` inputs.

    Args:
        members: ``S >= 1`` modules of identical structure (e.g. one actor per seed, each
            built after ``torch.manual_seed(seed)``). Their parameters and buffers are copied
            into one stack (``ensemble.params``, batch size ``[S]``); the members themselves
            are not kept.

    The input tensordict must have a leading dimension of size ``S``; entry ``i`` goes through
    copy ``i`` and the output keeps that leading dimension. ``member(i)`` gives copy ``i`` back
    as an ordinary module (for evaluation or a single-seed checkpoint).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> nets = []
        >>> for seed in range(3):
        ...     _ = torch.manual_seed(seed)
        ...     nets.append(TensorDictModule(torch.nn.Linear(4, 2), ["x"], ["y"]))
        >>> ensemble = SeedEnsemble(nets)
        >>> td = TensorDict({"x": torch.randn(3, 5, 4)}, [3, 5])
        >>> out = ensemble(td)
        >>> out["y"].shape
        torch.Size([3, 5, 2])
        >>> torch.allclose(out["y"][1], nets[1](td[1].clone())["y"])
        True
    """

    def __init__(self, members: Sequence[TensorDictModuleBase]) -> None:
        super().__init__()
        members = list(members)
        if not members:
            raise ValueError("SeedEnsemble needs at least one member module (got an empty list).")
        self.in_keys = list(members[0].in_keys)
        self.out_keys = list(members[0].out_keys)
        for i, m in enumerate(members[1:], 1):
            if list(m.in_keys) != self.in_keys or list(m.out_keys) != self.out_keys:
                raise ValueError(
                    f"member {i} reads {list(m.in_keys)} and writes {list(m.out_keys)}, member 0 reads "
                    f"{self.in_keys} and writes {self.out_keys}: the members must be copies of one module."
                )
        # deep copies: the caller's modules keep their own tensors, the ensemble owns the stack
        self.params = TensorDictParams(TensorDict.from_modules(*members).clone())
        # unregistered, so that parameters(), state_dict() and .to() see the stack only; every
        # tensor of the template is replaced by the stack's slice during a call
        self.__dict__["template"] = copy.deepcopy(members[0])

    @property
    def num_seeds(self) -> int:
        """``S``, the size of the leading (seed) dimension."""
        return int(self.params.batch_size[0])

    def _call_one(self, tensordict: TensorDictBase, params: TensorDictBase) -> TensorDictBase:
        with params.to_module(self.template, preserve_module_state=False):
            return self.template(tensordict)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Calls copy ``i`` on ``tensordict[i]`` for every ``i``, in one vmapped call."""
        if not tensordict.batch_dims or tensordict.batch_size[0] != self.num_seeds:
            raise ValueError(
                f"SeedEnsemble of {self.num_seeds} seeds got a tensordict of batch size "
                f"{list(tensordict.batch_size)}: its leading dimension must be the seed dimension "
                f"({self.num_seeds})."
            )
        # "different": a member that draws noise draws its own for every seed
        return torch.vmap(self._call_one, (0, 0), randomness="different")(tensordict, self.params)

    def member(self, index: int) -> TensorDictModuleBase:
        """Copy ``index`` as an ordinary module (a deep copy: training the ensemble leaves it alone)."""
        module = copy.deepcopy(self.template)
        with torch.no_grad():
            TensorDict.from_module(module).update_(self.params[index])
        return module

    def _apply(self, fn, *args, **kwargs):
        # keeps the template's plain attributes (e.g. a spec) on the stack's device and dtype
        self.template._apply(fn, *args, **kwargs)
        return super()._apply(fn, *args, **kwargs)

    def extra_repr(self) -> str:
        """The seed count and the template, in ``repr``."""
        return f"num_seeds={self.num_seeds}, template={type(self.template).__name__}"


def num_seeds_of(module: nn.Module) -> int | None:
    """``S`` when ``module`` runs ``S`` seeds at once, else ``None`` (one seed, no seed dimension).

    A :class:`SeedEnsemble`, or a wrapper that declares a ``num_seeds`` attribute (e.g. the TD3
    loss's min-of-twin-critics module on an ensemble critic).
    """
    seeds = getattr(module, "num_seeds", None)
    if seeds is None:  # a TensorDictModule / ValueOperator around a StackedMLP
        seeds = getattr(getattr(module, "module", None), "num_seeds", None)
    return None if seeds is None else int(seeds)


def _stackable(module: nn.Module) -> bool:
    return isinstance(module, nn.Sequential) and all(
        isinstance(m, (nn.Linear, nn.LayerNorm)) or next(m.parameters(), None) is None for m in module
    )


def stack_modules(members: Sequence[nn.Module]) -> nn.Module:
    """One module running ``members`` (one per seed) on inputs with a leading seed dimension.

    Every MLP inside the members (an ``nn.Sequential`` of ``Linear`` / ``LayerNorm`` /
    activations, e.g. TorchRL's ``MLP`` in an actor or a ``ValueOperator``) becomes a
    :class:`StackedMLP`; the rest of the module tree (TensorDict wrappers, ``TanhModule``
    bounds, keys) is member 0's, unchanged. Members holding any other parameterised layer
    are stacked whole as a :class:`SeedEnsemble` instead.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_robust.config import NetworkConfig
        >>> from torchrl_robust.modules.networks import make_actor
        >>> spec = Bounded(-torch.ones(2), torch.ones(2))
        >>> actors = [make_actor(spec, NetworkConfig(actor_cells=[8])) for _ in range(4)]
        >>> for a in actors:
        ...     _ = a(TensorDict({"observation": torch.randn(3)}, []))
        >>> stacked = stack_modules(actors)
        >>> stacked(TensorDict({"observation": torch.randn(4, 5, 3)}, [4, 5]))["action"].shape
        torch.Size([4, 5, 2])
        >>> num_seeds_of(stacked.module[0])
        4
    """
    members = list(members)
    template = copy.deepcopy(members[0])
    names = [n for n, m in template.named_modules() if n and _stackable(m)]
    # only outermost MLPs, and only if every parameter of the members lives in one of them
    names = [n for n in names if not any(n.startswith(o + ".") for o in names)]
    covered = sum(p.numel() for n in names for p in template.get_submodule(n).parameters())
    if not names or covered != sum(p.numel() for p in template.parameters()):
        return SeedEnsemble(members)
    for name in names:
        parent_name, _, child = name.rpartition(".")
        parent = template.get_submodule(parent_name) if parent_name else template
        setattr(parent, child, StackedMLP([m.get_submodule(name) for m in members]))
    return template


def unstack_module(stacked: nn.Module, index: int) -> nn.Module:
    """Seed ``index`` of a :func:`stack_modules` result, as an ordinary module (a copy)."""
    if isinstance(stacked, SeedEnsemble):
        return stacked.member(index)
    module = copy.deepcopy(stacked)
    for name, sub in list(module.named_modules()):
        if isinstance(sub, StackedMLP):
            parent_name, _, child = name.rpartition(".")
            parent = module.get_submodule(parent_name) if parent_name else module
            setattr(parent, child, sub.member(index))
    return module
