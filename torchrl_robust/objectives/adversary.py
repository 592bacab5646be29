"""AR-DDPG's adversary loss (Tessler et al., ICML 2019)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule
from torchrl.objectives.utils import _cache_values

from torchrl_robust.modules.alpha import AlphaReader, AlphaSchedule, as_alpha_schedule
from torchrl_robust.modules.mixing import mix_actions

__all__ = ["ARDDPGAdversaryLoss"]


def check_held_adversary(owner: str, loss: LossModule, adversary_network: TensorDictModule) -> None:
    """Raises unless ``adversary_network`` is the adversary network ``loss`` holds.

    A twin-critic loss (TD3's, SAC's) reads its own adversary in the TD target and the actor
    loss, so an adversary loss training another network would change nothing they see.
    """
    if not loss.has_adversary_network or loss.adversary_network is not adversary_network:
        held = type(loss.adversary_network).__name__ if loss.has_adversary_network else "none"
        name = type(loss).__name__
        raise ValueError(
            f"{owner} got {type(adversary_network).__name__}, not the adversary network the {name} holds "
            f"({held}): the TD target and the actor loss read that one, so training another would change "
            f"nothing they see. Pass the same object as {name}(adversary=...)."
        )


class ARDDPGAdversaryLoss(AlphaReader, LossModule):
    """Trains an adversary actor to minimise ``Q(s, (1-α)·π(s) + α·ā(s))``.

    Only the adversary's parameters receive gradients: the protagonist's action
    is computed with detached parameters and the critic is called with detached
    parameters. The policies see the current state ``s`` (the reference code's
    next-state input is a bug not copied here). The target copy of the adversary,
    used in the TD target, belongs to :class:`~torchrl_robust.RobustDDPGLoss`;
    this loss keeps none.

    ``adversary_loss`` ends in "loss", so TorchRL's loss metaclass runs it (and
    ``forward``) in the loss's deterministic exploration mode.

    Args:
        actor_network: the protagonist policy, writing ``tensor_keys.action``.
        value_network: the critic, reading observations and ``tensor_keys.action``.
        adversary_network: the adversary policy, writing ``tensor_keys.adversary_action``.

    Keyword Args:
        alpha: the mixing coefficient in ``[0, 1]``, or the run's shared
            :class:`~torchrl_robust.AlphaSchedule`.
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, Actor, ValueOperator
        >>> from torchrl_robust import ARDDPGAdversaryLoss
        >>> spec = Bounded(-torch.ones(2), torch.ones(2))
        >>> actor = Actor(MLP(in_features=4, out_features=2, num_cells=[16]), spec=spec)
        >>> adversary = Actor(MLP(in_features=4, out_features=2, num_cells=[16]), spec=spec,
        ...     out_keys=["adversary_action"])
        >>> critic = ValueOperator(MLP(in_features=6, out_features=1, num_cells=[16]),
        ...     in_keys=["observation", "action"], out_keys=["state_action_value"])
        >>> loss = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.1)
        >>> out = loss(TensorDict({"observation": torch.randn(8, 4)}, [8]))
        >>> out["loss_adversary"].backward()
        >>> all(p.grad is None for p in [*critic.parameters(), *actor.parameters()])
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable keys.

        Attributes:
            action (NestedKey): the protagonist's action. Defaults to ``"action"``.
            adversary_action (NestedKey): the adversary's action. Defaults to
                ``"adversary_action"``.
            state_action_value (NestedKey): the critic's output. Defaults to
                ``"state_action_value"``.
        """

        action: NestedKey = "action"
        adversary_action: NestedKey = "adversary_action"
        state_action_value: NestedKey = "state_action_value"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys = ["loss_adversary", "adversary_value"]

    actor_network: TensorDictModule
    value_network: TensorDictModule
    adversary_network: TensorDictModule
    actor_network_params: TensorDictParams
    value_network_params: TensorDictParams
    adversary_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    target_value_network_params: TensorDictParams
    target_adversary_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: TensorDictModule,
        value_network: TensorDictModule,
        adversary_network: TensorDictModule,
        *,
        alpha: float | AlphaSchedule = 0.1,
        reduction: str | None = None,
    ) -> None:
        super().__init__()
        self.convert_to_functional(actor_network, "actor_network")
        self.convert_to_functional(value_network, "value_network")
        self.convert_to_functional(adversary_network, "adversary_network")
        self.alpha_schedule = as_alpha_schedule(alpha)
        self.reduction = reduction or "mean"

    @property
    def in_keys(self) -> list[NestedKey]:
        """The observation keys the three networks read (actions are computed)."""
        keys = {*self.actor_network.in_keys, *self.adversary_network.in_keys, *self.value_network.in_keys}
        keys -= {self.tensor_keys.action, self.tensor_keys.adversary_action}
        return sorted(keys, key=str)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    @_cache_values
    def _cached_detached_actor_params(self):
        return self.actor_network_params.detach()

    @property
    @_cache_values
    def _cached_detached_value_params(self):
        return self.value_network_params.detach()

    def adversary_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Returns ``mean Q(s, mix(π(s), ā(s)))`` (to minimise) and metadata."""
        keys = self.tensor_keys
        td = tensordict.select(*self.in_keys, strict=False).detach()
        with (
            torch.no_grad(),
            self._cached_detached_actor_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            action = self.actor_network(td.clone(False)).get(keys.action)
        with self.adversary_network_params.to_module(self.adversary_network, preserve_module_state=False):
            adversary = self.adversary_network(td.clone(False)).get(keys.adversary_action)
        td.set(keys.action, mix_actions(action, adversary, self._alpha))
        with self._cached_detached_value_params.to_module(self.value_network, preserve_module_state=False):
            q = self.value_network(td).get(keys.state_action_value).squeeze(-1)
        loss = self._reduce_loss(q)
        return loss, {"adversary_value": q.detach().mean()}

    def _reduce_loss(self, loss: torch.Tensor) -> torch.Tensor:
        if self.reduction == "mean":
            return loss.mean()
        if self.reduction == "sum":
            return loss.sum()
        return loss

    # no automatic batch size for a keyword call: with the observation as its only input, the largest
    # shared leading shape would be [B, n_obs], and the first network's [B, n_act] output would not fit
    @dispatch(auto_batch_size=False)
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes the adversary loss."""
        loss, metadata = self.adversary_loss(tensordict)
        return TensorDict({"loss_adversary": loss, **metadata}, batch_size=[])
