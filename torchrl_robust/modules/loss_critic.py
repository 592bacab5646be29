"""A TorchRL loss's trained critic as a module: what the vertex search must read.

TorchRL's ``SACLoss``, ``TD3Loss`` and ``REDQLoss`` do not train the critic module you pass
them: they build ``num_qvalue_nets`` fresh copies of its parameters, stacked in
``loss.qvalue_network_params``, and optimise those. The module keeps its own (initial)
weights, so a :class:`~torchrl_robust.VertexAdversaryModule` built on it searches an
untrained critic without any error. :class:`LossCritic` runs the loss's critic network
with the parameters the loss holds *at each call*, so the search always reads what the
optimiser is training.
"""

from __future__ import annotations

from typing import Literal

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

__all__ = ["LossCritic"]

# (network attribute, parameter attribute, target-parameter attribute) of TorchRL's losses
_LAYOUTS = (
    ("qvalue_network", "qvalue_network_params", "target_qvalue_network_params"),  # SAC, TD3, REDQ, CQL
    ("value_network", "value_network_params", "target_value_network_params"),  # DDPG
)


class LossCritic(TensorDictModuleBase):
    """The critic a TorchRL loss trains, read from the loss's parameters at every call.

    Args:
        loss: a TorchRL loss holding its critic as ``qvalue_network`` +
            ``qvalue_network_params`` (``SACLoss``, ``TD3Loss``, ``REDQLoss``, ...; the
            parameters stacked with one entry per critic) or ``value_network`` +
            ``value_network_params`` (``DDPGLoss``).

    Keyword Args:
        reduce: with several critics, ``"min"`` (default) writes ``min_i Q_i``, the
            clipped double-Q value SAC's and TD3's targets use; ``"first"`` writes Q1
            (the critic TD3's actor ascends); an ``int`` picks that critic.
        target: read the target parameters (``target_*_params``) instead of the live ones.
        value_key: the critic's output key. Defaults to the loss's
            ``tensor_keys.state_action_value`` (or ``"state_action_value"``).

    The module holds no parameters of its own and does not register the loss (its
    ``state_dict`` is empty): checkpoint the loss. It reads the loss in the process that
    built it, so a multi-process collector's workers do not see later optimiser steps; use
    it in the main process (a single-process ``Collector``, the evaluation, the loss).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import NormalParamExtractor, TensorDictModule
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
        >>> from torchrl.objectives import SACLoss
        >>> from torchrl_robust import VertexAdversaryModule
        >>> from torchrl_robust.modules import LossCritic
        >>> spec = Bounded(-torch.ones(2), torch.ones(2))
        >>> net = TensorDictModule(torch.nn.Sequential(MLP(in_features=3, out_features=4, num_cells=[8]),
        ...     NormalParamExtractor()), ["observation"], ["loc", "scale"])
        >>> actor = ProbabilisticActor(
        ...     net, in_keys=["loc", "scale"], spec=spec, distribution_class=TanhNormal)
        >>> qvalue = ValueOperator(MLP(in_features=5, out_features=1, num_cells=[8]),
        ...     in_keys=["observation", "action"])
        >>> loss = SACLoss(actor, qvalue, num_qvalue_nets=2, action_spec=spec)
        >>> # the trained critics, not VertexAdversaryModule(qvalue, ...)
        >>> adversary = VertexAdversaryModule(LossCritic(loss), spec, alpha=0.1)
        >>> td = adversary(TensorDict({"observation": torch.randn(4, 3), "action": spec.rand((4,))}, [4]))
        >>> td["adversary_action"].shape
        torch.Size([4, 2])
    """

    def __init__(
        self,
        loss: nn.Module,
        *,
        reduce: Literal["min", "first"] | int = "min",
        target: bool = False,
        value_key: NestedKey | None = None,
    ) -> None:
        super().__init__()
        layout = next(
            (names for names in _LAYOUTS if hasattr(loss, names[0]) and names[1] in loss._modules), None
        )
        if layout is None:
            raise TypeError(
                f"{type(loss).__name__} holds no critic as qvalue_network + qvalue_network_params "
                "(SACLoss, TD3Loss, REDQLoss) or value_network + value_network_params (DDPGLoss): "
                "pass the critic module itself to VertexAdversaryModule."
            )
        network_name, params_name, target_name = layout
        if target and target_name not in loss._modules:
            raise ValueError(
                f"target=True, but {type(loss).__name__} keeps no {target_name} "
                "(built with delay_value=False?)."
            )
        if not (reduce in ("min", "first") or (isinstance(reduce, int) and not isinstance(reduce, bool))):
            raise ValueError(f"reduce={reduce!r} is not 'min', 'first' or a critic index.")
        network = getattr(loss, network_name)
        # kept out of the module tree: the loss owns these, and the network's own tensors
        # are the untrained ones this class exists to avoid
        self.__dict__["loss"] = loss
        self.__dict__["template"] = network  # VertexAdversaryModule reads its widths
        self.params_name = target_name if target else params_name
        self.reduce = reduce
        if value_key is None:
            value_key = getattr(
                getattr(loss, "tensor_keys", None), "state_action_value", "state_action_value"
            )
        self.value_key = value_key
        self.in_keys = list(network.in_keys)
        self.out_keys = [value_key]
        stacked = self.params.batch_dims > 0
        self.num_critics = int(self.params.batch_size[0]) if stacked else 1
        if isinstance(reduce, int) and not 0 <= reduce < self.num_critics:
            raise ValueError(
                f"reduce={reduce} is not a critic index: the loss has {self.num_critics} critic(s)."
            )

    @property
    def params(self) -> TensorDictBase:
        """The parameters the loss holds now (re-read at every call: ``loss.to(...)`` replaces them)."""
        return getattr(self.loss, self.params_name)

    def _one(self, tensordict: TensorDictBase, params: TensorDictBase) -> torch.Tensor:
        with params.to_module(self.template, preserve_module_state=False):
            return self.template(tensordict.clone(False)).get(self.value_key)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Writes ``value_key``: the chosen critic, or the minimum over them, at the loss's parameters."""
        params = self.params
        if params.batch_dims == 0:
            value = self._one(tensordict, params)
        elif self.reduce == "min":
            value = (
                torch.stack([self._one(tensordict, params[i]) for i in range(self.num_critics)]).min(0).values
            )
        else:
            value = self._one(tensordict, params[0 if self.reduce == "first" else self.reduce])
        tensordict.set(self.value_key, value)
        return tensordict
