"""Actor, critic and adversary networks from a network config (bounds from the action spec)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, TanhModule, ValueOperator

__all__ = ["NetworkSpec", "make_actor", "make_critic"]

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU, "elu": nn.ELU}


class NetworkSpec(Protocol):
    """What the builders read (``torchrl_robust.config.NetworkConfig`` has it)."""

    actor_cells: Sequence[int]
    critic_cells: Sequence[int]
    actor_activation: str
    critic_activation: str
    critic_layer_norm: bool


def _mlp(out_features: int, cells: Sequence[int], activation: str, layer_norm: bool = False) -> MLP:
    if str(activation) not in _ACTIVATIONS:
        raise ValueError(f"activation={activation!r} is not one of {sorted(_ACTIVATIONS)}.")
    norm = {}
    if layer_norm:  # after each hidden linear layer, before its activation (Tessler et al.'s critic)
        norm = {"norm_class": nn.LayerNorm, "norm_kwargs": [{"normalized_shape": c} for c in cells]}
    return MLP(
        out_features=out_features,
        num_cells=list(cells),
        activation_class=_ACTIVATIONS[str(activation)],
        **norm,
    )


def make_actor(
    spec: Bounded, cfg: NetworkSpec, *, out_key: str = "action", in_keys: Sequence[str] = ("observation",)
) -> TensorDictSequential:
    """A deterministic policy: MLP then ``TanhModule`` into the spec's box (bounds from the spec).

    With ``out_key="adversary_action"`` it is AR-DDPG's adversary network.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_robust.config import NetworkConfig
        >>> spec = Bounded(-torch.ones(2), 2 * torch.ones(2))
        >>> actor = make_actor(spec, NetworkConfig(actor_cells=[8]))
        >>> a = actor(TensorDict({"observation": torch.randn(4, 3)}, [4]))["action"]
        >>> bool(((a >= -1) & (a <= 2)).all())
        True
    """
    param_key = f"{out_key}_param"
    return TensorDictSequential(
        TensorDictModule(
            _mlp(spec.shape[-1], cfg.actor_cells, cfg.actor_activation), list(in_keys), [param_key]
        ),
        TanhModule([param_key], [out_key], spec=spec),
    )


def make_critic(cfg: NetworkSpec, in_keys: Sequence[str] = ("observation", "action")) -> ValueOperator:
    """``Q(s, a)``: an MLP on the concatenated inputs, writing ``state_action_value``.

    With ``cfg.critic_layer_norm`` every hidden layer is ``Linear → LayerNorm → activation``.
    """
    return ValueOperator(
        _mlp(1, cfg.critic_cells, cfg.critic_activation, getattr(cfg, "critic_layer_norm", False)),
        in_keys=list(in_keys),
        out_keys=["state_action_value"],
    )
