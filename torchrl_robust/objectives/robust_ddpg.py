"""The protagonist-and-critic loss of AR-DDPG and EAR-DDPG, derived from TorchRL's DDPGLoss."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase, dispatch
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.envs.utils import step_mdp
from torchrl.objectives import DDPGLoss
from torchrl.objectives.utils import ValueEstimators, _cache_values, dispatch_value_estimator, distance_loss

from torchrl_robust.modules.alpha import AlphaReader, AlphaSchedule, as_alpha_schedule
from torchrl_robust.modules.mixing import mix_actions
from torchrl_robust.modules.vertex_adversary import VertexAdversaryModule
from torchrl_robust.objectives.bound import bound_or_swapped

__all__ = ["RobustDDPGLoss", "bind_adversary", "check_executed_action_key"]


def bind_adversary(
    loss,
    adversary: TensorDictModuleBase | None,
    *,
    critic: TensorDictModuleBase,
    alpha: float | AlphaSchedule | None,
    delay_adversary: bool,
) -> None:
    """Registers a robust loss's adversary and binds its α owner (shared by the DDPG and TD3 losses).

    A :class:`~torchrl_robust.VertexAdversaryModule` must be built on ``critic`` and is kept out of the
    registered submodules (as TorchRL keeps the critic: its parameters live in the loss's params); an
    adversary network is made functional with a target copy. ``alpha=None`` takes the vertex module's
    schedule (or 0.1 with a network, 0 without an adversary); the vertex module always reads the
    loss's schedule afterwards.
    """
    name = type(loss).__name__
    loss.__dict__["vertex_adversary"] = None
    if isinstance(adversary, VertexAdversaryModule):
        if adversary.critic is not critic:
            raise ValueError(
                f"the VertexAdversaryModule must be built on the same critic object that {name} trains "
                "(the first one, if a list), so that the loss can load target parameters into it: "
                "VertexAdversaryModule(critic, action_spec, ...)."
            )
        loss.__dict__["vertex_adversary"] = adversary
    elif adversary is not None:
        loss.convert_to_functional(adversary, "adversary_network", create_target_params=delay_adversary)
    elif alpha is not None and float(alpha) != 0:
        raise ValueError(
            f"{name}(alpha={alpha}) got no adversary: pass adversary= (a VertexAdversaryModule or an "
            "adversary actor), or alpha=0 for the nominal loss."
        )
    vertex = loss.vertex_adversary
    if isinstance(alpha, AlphaSchedule):
        loss.alpha_schedule = alpha
    elif vertex is not None:
        loss.alpha_schedule = vertex.alpha_schedule
        if alpha is not None:
            loss.alpha = alpha  # the shared owner's value
    else:
        loss.alpha_schedule = as_alpha_schedule(0.0 if adversary is None else 0.1 if alpha is None else alpha)
    if vertex is not None:
        vertex.alpha = loss.alpha_schedule  # the search mixes with the loss's α, always


def check_executed_action_key(key: NestedKey) -> NestedKey:
    """Refuses the root ``executed_action`` key, which holds the *previous* step's action.

    :class:`~torchrl_robust.ActionMixTransform` records what the env ran under
    ``("next", "executed_action")``; as an observation, ``step_mdp`` copies it to the
    root of the following step, so a collected frame's root ``"executed_action"`` is the
    action of the step before (zeros after a reset). Training on it is an off-by-one
    error with no symptom, so the losses refuse it.

    Examples:
        >>> check_executed_action_key(("next", "executed_action"))
        ('next', 'executed_action')
        >>> check_executed_action_key("executed_action")
        Traceback (most recent call last):
            ...
        ValueError: executed_action='executed_action' is the root key, ...
    """
    unravelled = unravel_key(key)
    parts = (unravelled,) if isinstance(unravelled, str) else unravelled
    if parts[-1] == "executed_action" and parts[0] != "next":
        raise ValueError(
            f"executed_action={key!r} is the root key, which ActionMixTransform fills with the "
            "previous step's executed action (zeros after a reset): the critic would train on the "
            f"wrong action. Use ('next', {parts[-1]!r}) (the default), the action this frame executed."
        )
    return key


class RobustDDPGLoss(AlphaReader, DDPGLoss):
    """DDPG's actor and critic losses in the NR-MDP, against a vertex or a learned adversary.

    With ``ā`` the adversary's action and ``mix(a, ā) = (1-α)·a + α·ā``:

    - actor loss: ``-Q(s, mix(π(s), ā(s)))`` with ``ā`` held fixed. For a
      :class:`~torchrl_robust.VertexAdversaryModule` the minimising vertex is found
      without gradients, then the critic is called once, differentiably, at that
      vertex (Danskin's theorem: that is the gradient of ``min_v Q``). Both
      policies see the current state ``s`` (the reference AR-DDPG code feeds the
      next state to the policies: a bug not copied here).
    - value loss: the critic is trained on the action the env executed (see
      :meth:`executed_action`), towards
      ``r + γ·(1 - terminated)·Q'(s', mix(π'(s'), ā'(s')))`` with the target actor and
      either the target adversary network (AR-DDPG) or the vertex search run on the
      target critic at the target actor's action (EAR-DDPG). Truncated episodes
      bootstrap; terminated ones do not.

    With ``alpha=0`` and no adversary the losses equal :class:`~torchrl.objectives.DDPGLoss`'s.
    ``SoftUpdate(loss, tau=...)`` updates every target network, the adversary's included.

    Args:
        actor_network: the protagonist policy, writing ``tensor_keys.action``.
            If the actor does not write ``"action"`` and exactly one of its
            ``out_keys`` is read by the critic, that key becomes
            ``tensor_keys.action`` (so an actor writing ``"act"`` works as it does
            with ``DDPGLoss``); otherwise call ``set_keys(action=...)``.
        value_network: the critic, reading observations and ``tensor_keys.action``.

    Keyword Args:
        adversary: ``None`` (plain DDPG, needs ``alpha=0``), a
            :class:`~torchrl_robust.VertexAdversaryModule` built on ``value_network``
            (EAR-DDPG), or an adversary actor writing ``tensor_keys.adversary_action``
            (AR-DDPG; this loss keeps its parameters detached and only uses its target
            copy for the TD target: train it with :class:`~torchrl_robust.ARDDPGAdversaryLoss`).
        alpha: the mixing coefficient in ``[0, 1]``, or the run's shared
            :class:`~torchrl_robust.AlphaSchedule` (the one the env's
            ``ActionMixTransform`` reads). ``None`` (default): the vertex adversary's
            schedule, or 0.1 with an adversary network, or 0 without an adversary.
            A vertex adversary always shares the loss's schedule.
        delay_adversary: keep a target copy of the adversary network (default ``True``).

    The other keyword arguments (``loss_function``, ``delay_actor``, ``delay_value``, ``gamma``,
    ``separate_losses``, ``reduction``, ``use_prioritized_weights``) are those of
    :class:`~torchrl.objectives.DDPGLoss`, forwarded to it unchanged (so ``gamma=`` raises
    TorchRL's deprecation ``TypeError`` and ``use_prioritized_weights=False`` ignores
    ``priority_weight``).

    The output holds :class:`~torchrl.objectives.DDPGLoss`'s keys, shapes and
    gradients: ``loss_actor``, ``loss_value`` and ``pred_value`` carry gradients,
    ``td_error``, ``target_value``, ``pred_value_max`` and ``target_value_max`` do
    not. Summing every entry (``loss_td.sum(reduce=True)``, as some TorchRL scripts
    do) therefore gives the same parameter gradients as ``DDPGLoss`` at ``alpha=0``.

    ``loss.to(...)``, ``loss.double()`` and the like also move the vertex adversary's
    bounds (it is not a registered submodule: it holds the critic, whose parameters
    already live in ``value_network_params``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, Actor, TanhModule, ValueOperator
        >>> from tensordict.nn import TensorDictSequential
        >>> from torchrl_robust import RobustDDPGLoss, VertexAdversaryModule
        >>> n_obs, n_act = 4, 2
        >>> spec = Bounded(-torch.ones(n_act), torch.ones(n_act))
        >>> actor = Actor(MLP(in_features=n_obs, out_features=n_act, num_cells=[16]), spec=spec, safe=True)
        >>> critic = ValueOperator(MLP(in_features=n_obs + n_act, out_features=1, num_cells=[16]),
        ...     in_keys=["observation", "action"], out_keys=["state_action_value"])
        >>> loss = RobustDDPGLoss(actor, critic, adversary=VertexAdversaryModule(critic, spec, alpha=0.1),
        ...     alpha=0.1, delay_actor=True)
        >>> data = TensorDict({
        ...     "observation": torch.randn(8, n_obs), "action": spec.rand((8,)),
        ...     "adversary_action": spec.rand((8,)),
        ...     ("next", "observation"): torch.randn(8, n_obs), ("next", "reward"): torch.randn(8, 1),
        ...     ("next", "done"): torch.zeros(8, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(8, 1, dtype=torch.bool)}, [8])
        >>> out = loss(data)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_value']
        >>> out["pred_value"].requires_grad  # DDPGLoss's outputs, gradients included
        True
        >>> out.sum(reduce=True).backward()  # a TorchRL-script style update
        >>> {"adversary_action", ("next", "executed_action")} <= set(loss.in_keys)
        True
        >>> loss.double().vertex_adversary.low.dtype  # dtype and device moves reach the bounds
        torch.float64
    """

    @dataclass
    class _AcceptedKeys(DDPGLoss._AcceptedKeys):
        """Configurable keys, on top of :class:`~torchrl.objectives.DDPGLoss`'s.

        Attributes:
            action (NestedKey): the protagonist's action, written by the actor and
                read by the critic. Defaults to ``"action"``.
            adversary_action (NestedKey): the adversary's action. Defaults to
                ``"adversary_action"``.
            executed_action (NestedKey): the action the env executed, as recorded by
                :class:`~torchrl_robust.ActionMixTransform`. Defaults to
                ``("next", "executed_action")``.
        """

        action: NestedKey = "action"
        adversary_action: NestedKey = "adversary_action"
        executed_action: NestedKey = ("next", "executed_action")

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    # DDPGLoss's outputs exactly, so α = 0 is DDPGLoss inside TorchRL's scripts too
    # (keyword calls return them in this order).
    out_keys = list(DDPGLoss.out_keys)

    adversary_network: TensorDictModule
    adversary_network_params: TensorDictParams
    target_adversary_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: TensorDictModule,
        value_network: TensorDictModule,
        *,
        adversary: TensorDictModuleBase | None = None,
        alpha: float | AlphaSchedule | None = None,
        loss_function: str = "l2",
        delay_actor: bool = False,
        delay_value: bool = True,
        delay_adversary: bool = True,
        gamma: float | None = None,
        separate_losses: bool = False,
        reduction: str | None = None,
        use_prioritized_weights: str | bool = "auto",
    ) -> None:
        super().__init__(
            actor_network,
            value_network,
            loss_function=loss_function,
            delay_actor=delay_actor,
            delay_value=delay_value,
            gamma=gamma,
            separate_losses=separate_losses,
            reduction=reduction,
            use_prioritized_weights=use_prioritized_weights,
        )
        self._infer_action_key(actor_network, value_network)
        # Built now rather than on first access (as DDPGLoss does): under torch.compile
        # the lazy build fails a guard on the second call and costs a recompile. An
        # adversary network registered below refreshes them (convert_to_functional).
        self._set_in_keys()
        self.delay_adversary = delay_adversary
        bind_adversary(self, adversary, critic=value_network, alpha=alpha, delay_adversary=delay_adversary)

    # ------------------------------------------------------------------ config

    def set_keys(self, **kwargs) -> None:
        """As ``LossModule.set_keys``; refuses the root ``executed_action`` (stale by one step)."""
        if kwargs.get("executed_action") is not None:
            check_executed_action_key(kwargs["executed_action"])
        super().set_keys(**kwargs)

    @property
    def has_adversary_network(self) -> bool:
        """Whether the adversary is a learned network (AR-DDPG)."""
        return "adversary_network_params" in self._modules

    def _infer_action_key(
        self, actor_network: TensorDictModuleBase, value_network: TensorDictModuleBase
    ) -> None:
        """Sets ``tensor_keys.action`` to the actor's output the critic reads, if unambiguous.

        ``DDPGLoss`` has no action key: whatever the actor writes, the critic reads. This
        loss must know the key to mix the adversary in, so an actor writing e.g.
        ``"act"`` is followed when it is the only actor output among the critic's inputs
        (an actor output only kept for logging, such as ``"loc"``, is not a candidate).
        """
        actor_out = [unravel_key(k) for k in actor_network.out_keys]
        if unravel_key(self.tensor_keys.action) in actor_out:
            return
        critic_in = {unravel_key(k) for k in value_network.in_keys}
        candidates = [k for k in actor_out if k in critic_in]
        if len(candidates) == 1:
            self.set_keys(action=candidates[0])
        # Otherwise left as is: set_keys(action=...) may still follow, and the first
        # forward call names it if the actor does not write tensor_keys.action.

    def _actor_action(self, td: TensorDictBase) -> torch.Tensor:
        """The protagonist's action the actor just wrote into ``td``, or a clear error."""
        action = td.get(self.tensor_keys.action, None)
        if action is None:
            raise KeyError(
                f"the actor did not write tensor_keys.action={self.tensor_keys.action!r} (its "
                f"out_keys are {self.actor_network.out_keys}, the critic reads "
                f"{self.value_network.in_keys}): call loss.set_keys(action=<the actor output "
                "the critic reads>)."
            )
        return action

    def _set_in_keys(self):
        super()._set_in_keys()
        keys = self.tensor_keys
        # The adversary's and the executed action are read from the batch (optional:
        # executed_action falls back to mixing the stored actions), so a keyword call
        # (dispatch) must pass them through and td.select(*loss.in_keys) keep them.
        extra = {
            unravel_key(keys.action),
            unravel_key(keys.adversary_action),
            unravel_key(keys.executed_action),
        }
        if self.has_adversary_network:
            for key in self.adversary_network.in_keys:
                extra |= {unravel_key(key), unravel_key(("next", key))}
        self._in_keys = sorted(set(self._in_keys) | extra, key=str)

    def convert_to_functional(self, module: TensorDictModuleBase, module_name: str, *args, **kwargs) -> None:
        """As TorchRL's ``LossModule.convert_to_functional``; a network registered later joins ``in_keys``."""
        super().convert_to_functional(module, module_name, *args, **kwargs)
        if self._in_keys is not None:
            self._set_in_keys()

    def _apply(self, fn, *args, **kwargs):
        # The vertex module lives outside the registered submodules (its critic's
        # tensors are value_network_params'), so nn.Module._apply never reaches its
        # own buffers (the box bounds): move those alone, not its critic.
        module = super()._apply(fn, *args, **kwargs)
        if self.vertex_adversary is not None:
            self.vertex_adversary._apply(fn, recurse=False)
        return module

    @property
    def _adversary_in_keys(self) -> list[NestedKey]:
        return list(self.adversary_network.in_keys) if self.has_adversary_network else []

    @property
    def _param_names(self) -> tuple[str, ...]:
        # what DDPGLoss clears for torch.compile, plus the adversary's
        names = (
            "value_network_params",
            "target_value_network_params",
            "target_actor_network_params",
            "actor_network_params",
        )
        if self.has_adversary_network:
            names += ("adversary_network_params", "target_adversary_network_params")
        return names

    def make_value_estimator(self, value_type: ValueEstimators = None, **hyperparams):
        """Builds the value estimator; the next-state value is supplied by :meth:`loss_value`."""
        value_type, hp = self._prepare_value_estimator_kwargs(value_type, **hyperparams)
        if value_type is None:
            return self
        # As in TD3Loss: the next-state value is computed by hand (robust target)
        # and read from ("next", state_action_value) by the estimator.
        dispatch_value_estimator(
            self,
            value_type,
            supported=self.SUPPORTED_VALUE_ESTIMATORS,
            tensor_keys={
                "value": self.tensor_keys.state_action_value,
                "reward": self.tensor_keys.reward,
                "done": self.tensor_keys.done,
                "terminated": self.tensor_keys.terminated,
            },
            value_network=None,
            **hp,
        )

    @property
    @_cache_values
    def _cached_detached_adversary_params(self):
        return self.adversary_network_params.detach()

    # ------------------------------------------------------------------ pieces
    def adversary_action(self, tensordict: TensorDictBase, *, target: bool = False) -> torch.Tensor:
        """The adversary's action at the (protagonist) action already in ``tensordict``.

        Never carries gradients. ``target=True`` uses the target adversary network,
        or runs the vertex search on the target critic.
        """
        with torch.no_grad():
            if self.vertex_adversary is not None:
                params = self.target_value_network_params if target else self._cached_detached_value_params
                with params.to_module(self.value_network, preserve_module_state=False):
                    return self.vertex_adversary.worst_vertex(tensordict)[0]
            if self.has_adversary_network:
                params = (
                    self.target_adversary_network_params if target else self._cached_detached_adversary_params
                )
                name = "target_adversary" if target else "detached_adversary"
                with bound_or_swapped(self, name, self.adversary_network, params) as adversary:
                    td = tensordict.select(*self.adversary_network.in_keys, strict=False)
                    return adversary(td).get(self.tensor_keys.adversary_action)
        return self._actor_action(tensordict).detach()

    def executed_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The action the critic is trained on: what the env executed.

        Reads ``tensor_keys.executed_action`` (written by ``ActionMixTransform``);
        without it, recomputes ``mix(action, adversary_action)`` from the stored
        keys; with neither, ``action`` is used only when ``alpha == 0``.
        """
        keys = self.tensor_keys
        executed = tensordict.get(keys.executed_action, None)
        if executed is not None:
            return executed
        action = tensordict.get(keys.action, None)
        if action is None:
            raise KeyError(
                f"the batch has neither {keys.executed_action!r} nor tensor_keys.action="
                f"{keys.action!r}, so the critic has no action to train on: call "
                "loss.set_keys(action=<the actor output the critic reads>) (and "
                "executed_action=... if the executed action is stored elsewhere)."
            )
        adversary = tensordict.get(keys.adversary_action, None)
        if adversary is not None:
            return mix_actions(action, adversary, self._alpha)
        if self._alpha == 0:
            return action
        raise KeyError(
            f"{type(self).__name__}(alpha={self._alpha}) found neither {keys.executed_action!r} nor "
            f"{keys.adversary_action!r} in the batch: the critic must train on the executed "
            "action; collect with ActionMixTransform or set_keys(executed_action=...)."
        )

    def _mixed_q(self, td: TensorDictBase, adversary: torch.Tensor, critic: nn.Module) -> torch.Tensor:
        """Q of ``critic`` (the value network with a set swapped in, or a bound copy) at the mix."""
        key = self.tensor_keys.action
        td.set(key, mix_actions(td.get(key), adversary, self._alpha))
        return critic(td).get(self.tensor_keys.state_action_value).squeeze(-1)

    # ------------------------------------------------------------------ losses
    def loss_actor(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Returns ``mean -Q(s, mix(π(s), ā(s)))`` with the adversary fixed, and metadata."""
        weights = self._maybe_get_priority_weight(tensordict)
        td = tensordict.select(*self.actor_in_keys, *self.value_exclusive_keys, strict=False).detach()
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td = self.actor_network(td)
        action = self._actor_action(td)
        adversary = self.adversary_action(td) if self._alpha > 0 else action.detach()
        detached = self._cached_detached_value_params
        with bound_or_swapped(self, "detached_critic", self.value_network, detached) as critic:
            q = self._mixed_q(td, adversary, critic)
        loss_actor = self._reduce_loss(-q, tensordict=tensordict, weights=weights)
        self._clear_weakrefs(tensordict, loss_actor, *self._param_names)
        # DDPGLoss's actor loss has no metadata (with mean reduction, -loss_actor is
        # the mean Q under the adversary).
        return loss_actor, {}

    def loss_value(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Returns the TD loss of the critic on the executed action, and metadata."""
        weights = self._maybe_get_priority_weight(tensordict)
        keys = self.tensor_keys
        td = tensordict.select(*self.value_network.in_keys, strict=False).detach()
        td.set(keys.action, self.executed_action(tensordict).detach())
        with self.value_network_params.to_module(self.value_network, preserve_module_state=False):
            pred_val = self.value_network(td).get(keys.state_action_value).squeeze(-1)

        data, tensordict = tensordict, tensordict.clone(False)
        with torch.no_grad():
            next_td = step_mdp(tensordict, keep_other=False).select(
                *self.actor_in_keys, *self.value_network.in_keys, *self._adversary_in_keys, strict=False
            )
            target_actor, target_critic = self.target_actor_network_params, self.target_value_network_params
            with bound_or_swapped(self, "target_actor", self.actor_network, target_actor) as actor:
                next_td = actor(next_td)
            if self._alpha > 0 and self.vertex_adversary is not None:
                # the search reads the value network: the target set swapped in. It already evaluated
                # Q' at the chosen vertex: no second critic call
                with target_critic.to_module(self.value_network, preserve_module_state=False):
                    next_value = self.vertex_adversary.worst_vertex(next_td)[1].squeeze(-1)
            else:
                if self._alpha > 0:
                    next_adversary = self.adversary_action(next_td, target=True)
                else:
                    next_adversary = self._actor_action(next_td)
                with bound_or_swapped(self, "target_critic", self.value_network, target_critic) as critic:
                    next_value = self._mixed_q(next_td, next_adversary, critic)
        tensordict.set(("next", keys.state_action_value), next_value.unsqueeze(-1))
        target_value = self.value_estimator.value_estimate(tensordict).squeeze(-1)

        loss_value = distance_loss(pred_val, target_value, loss_function=self.loss_function)
        td_error = (pred_val - target_value).pow(2).detach()
        if data.device is not None:
            td_error = td_error.to(data.device)
        data.set(keys.priority, td_error, inplace=True)
        with torch.no_grad():
            # pred_value keeps its graph, as in DDPGLoss: scripts that sum every output
            # (loss_td.sum(reduce=True)) then get DDPGLoss's critic gradients at α = 0.
            metadata = {
                "td_error": td_error,
                "pred_value": pred_val,
                "target_value": target_value,
                "target_value_max": target_value.max(),
                "pred_value_max": pred_val.max(),
            }
        loss_value = self._reduce_loss(loss_value, tensordict=tensordict, weights=weights)
        self._clear_weakrefs(data, *self._param_names)
        return loss_value, metadata

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes both losses; writes ``td_error`` into ``tensordict`` for prioritised replay."""
        loss_value, metadata = self.loss_value(tensordict)
        loss_actor, metadata_actor = self.loss_actor(tensordict)
        metadata.update(metadata_actor)
        td_out = TensorDict({"loss_actor": loss_actor, "loss_value": loss_value, **metadata}, batch_size=[])
        self._clear_weakrefs(tensordict, td_out, *self._param_names)
        return td_out
