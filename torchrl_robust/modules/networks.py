"""Actor, critic and adversary networks from a network config (bounds from the action spec)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, ProbabilisticActor, TanhModule, TanhNormal, ValueOperator

__all__ = ["NetworkSpec", "make_actor", "make_critic", "make_stochastic_actor"]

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


def make_stochastic_actor(
    spec: Bounded,
    cfg: NetworkSpec,
    *,
    scale_lb: float = 0.1,
    in_keys: Sequence[str] = ("observation",),
) -> ProbabilisticActor:
    """SAC's policy: an MLP writing ``loc`` and ``scale``, then a ``TanhNormal`` into the spec's box.

    The ``TanhNormal``'s ``low`` / ``high`` are the spec's bounds (an asymmetric box works), so a
    sample, the deterministic action (``ExplorationType.DETERMINISTIC``: the squashed mean, what
    the evaluation runs) and the log-probability all live in the env's box. The scale is a
    softplus shifted to give 1 at 0, floored at ``scale_lb`` (TorchRL's sota SAC: 0.1).

    Args:
        spec: the ``Bounded`` action spec (e.g. ``env.full_action_spec_unbatched["action"]``).
        cfg: the network config (``actor_cells``, ``actor_activation``).

    Keyword Args:
        scale_lb: the smallest standard deviation of the pre-tanh Gaussian (> 0).
        in_keys: the observation keys the MLP reads.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl.envs.utils import ExplorationType, set_exploration_type
        >>> from torchrl_robust.config import NetworkConfig
        >>> spec = Bounded(-torch.ones(2), 2 * torch.ones(2))
        >>> actor = make_stochastic_actor(spec, NetworkConfig(actor_cells=[8]))
        >>> td = TensorDict({"observation": torch.randn(4, 3)}, [4])
        >>> with set_exploration_type(ExplorationType.RANDOM):  # a sample: what a Collector runs
        ...     a, b = actor(td.clone())["action"], actor(td.clone())["action"]
        >>> bool(((a >= -1) & (a <= 2)).all()), torch.equal(a, b)
        (True, False)
        >>> with set_exploration_type(ExplorationType.DETERMINISTIC):  # the evaluation's action
        ...     mean = actor(td.clone())["action"]
        >>> torch.equal(actor(td.clone())["action"], mean)  # outside any context: deterministic too
        True
        >>> actor.get_dist(td.clone()).log_prob(a).shape
        torch.Size([4])
    """
    if not scale_lb > 0:
        raise ValueError(f"scale_lb={scale_lb} must be positive (the policy's smallest standard deviation).")
    low, high = spec.space.low, spec.space.high
    net = TensorDictModule(
        nn.Sequential(
            _mlp(2 * spec.shape[-1], cfg.actor_cells, cfg.actor_activation),
            NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=scale_lb),
        ),
        in_keys=list(in_keys),
        out_keys=["loc", "scale"],
    )
    return ProbabilisticActor(
        net,
        in_keys=["loc", "scale"],
        out_keys=["action"],
        spec=spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high, "tanh_loc": False},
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
