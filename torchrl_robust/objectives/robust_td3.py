"""TD3 in the NR-MDP: the twin-critic protagonist loss of AR-TD3 and EAR-TD3, and AR-TD3's adversary loss."""

from __future__ import annotations

import gc
import weakref
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.data import Bounded, Composite, TensorSpec
from torchrl.envs.utils import step_mdp
from torchrl.objectives import TD3Loss
from torchrl.objectives.utils import _cache_values, _vmap_func, distance_loss

from torchrl_robust._specs import bounded_action_spec
from torchrl_robust.modules.alpha import AlphaReader, AlphaSchedule
from torchrl_robust.modules.ensemble import num_seeds_of
from torchrl_robust.modules.mixing import mix_actions
from torchrl_robust.modules.vertex_adversary import VertexAdversaryModule
from torchrl_robust.objectives.adversary import ARDDPGAdversaryLoss, check_held_adversary
from torchrl_robust.objectives.bound import bound_copies, bound_or_swapped, stacked_values
from torchrl_robust.objectives.robust_ddpg import RobustDDPGLoss, bind_adversary, check_executed_action_key

__all__ = ["ARTD3AdversaryLoss", "RobustTD3Loss", "action_spec_of"]


def action_spec_of(actor: TensorDictModuleBase, action_key: NestedKey = "action") -> Bounded:
    """The ``Bounded`` box of ``action_key`` declared by ``actor`` (an ``Actor``'s or ``TanhModule``'s spec).

    Raises:
        ValueError: no submodule of ``actor`` declares a spec for ``action_key``.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded
        >>> from torchrl_robust.config import NetworkConfig
        >>> from torchrl_robust.modules.networks import make_actor
        >>> actor = make_actor(Bounded(-2 * torch.ones(3), 2 * torch.ones(3)), NetworkConfig(actor_cells=[8]))
        >>> action_spec_of(actor).space.high.tolist()
        [2.0, 2.0, 2.0]
    """
    key = unravel_key(action_key)
    # a SeedEnsemble's template (one seed's module) declares the spec; the stack does not
    for module in getattr(actor, "template", actor).modules():
        spec = getattr(module, "spec", None)
        if isinstance(spec, Composite) and key in spec.keys(True, True):
            return bounded_action_spec(spec, key)
        out_keys = [unravel_key(k) for k in getattr(module, "out_keys", [])]
        if isinstance(spec, Bounded) and key in out_keys:
            return bounded_action_spec(spec, key)
    raise ValueError(
        f"{type(actor).__name__} declares no spec for {action_key!r} (no Actor / TanhModule with a "
        "Bounded spec inside it): pass action_spec= (e.g. env.full_action_spec_unbatched['action']) "
        "or bounds=(low, high)."
    )


# critic module -> the loss whose Q1 it is tied to. Outside the module (not an attribute) so that a deepcopy
# of a loss, whose critic is a new module, ties its copy afresh.
_TIED_TO: weakref.WeakKeyDictionary[nn.Module, weakref.ReferenceType] = weakref.WeakKeyDictionary()


def _tied_owner(critic: nn.Module) -> nn.Module | None:
    """The live loss whose Q1 ``critic`` is tied to, or ``None``."""
    owner = _TIED_TO.get(critic)
    if owner is None or owner() is None:
        return None
    gc.collect()  # a loss no one holds any more may wait in a reference cycle: only a reachable one counts
    return owner()


def check_untied(critic: nn.Module | list[nn.Module], loss_name: str) -> None:
    """Refuses a critic module whose tensors another live twin-critic loss has tied to its Q1.

    Called before a loss is built (nothing shared is touched when it refuses): tying the module again would
    leave the first loss's module (its vertex module, the attack, the calibration, its checkpoints)
    reading the second loss's Q1.
    """
    critic = critic[0] if isinstance(critic, (list, tuple)) else critic
    other = _tied_owner(critic)
    if other is not None:
        raise ValueError(
            f"this critic module is already tied to another {type(other).__name__}'s Q1 (its "
            f"qvalue_network), so a {loss_name} tying it would leave that loss's critic module reading this "
            "one's Q1. Give each loss its own critic (copy.deepcopy(critic), and a vertex module built on "
            "that copy), or pass tie_qvalue_network=False to this one."
        )


class _MinOfCritics(TensorDictModuleBase):
    """``min_i Q_i(s, a)`` over the twin critics, with the stacked parameters the loss loads.

    The loss's target vertex search runs a :class:`VertexAdversaryModule` on this
    module, so the search (exhaustive/sign/auto, chunking, tie-breaking) is the
    package's one implementation, on the clipped double-Q value.
    """

    def __init__(self, critic: TensorDictModuleBase, num_critics: int, value_key: NestedKey, **vmap_kwargs):
        super().__init__()
        # registered so that the search's memory estimate reads the critic's layer widths
        self.critic = critic
        self.in_keys = list(critic.in_keys)
        self.out_keys = [value_key]
        self.value_key = value_key
        self.num_critics = num_critics
        # a SeedEnsemble critic: the vertex search keeps the seed dimension apart
        self.num_seeds = num_seeds_of(critic)
        self.__dict__["_vmap"] = _vmap_func(critic, **vmap_kwargs)
        self.__dict__["params"] = None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.params is None:
            raise RuntimeError("_MinOfCritics runs inside RobustTD3Loss only (it loads the critics' params).")
        td = tensordict.select(*self.in_keys).expand(self.num_critics, *tensordict.batch_size)
        q = self._vmap(td, self.params).get(self.value_key)
        tensordict.set(self.value_key, q.min(0).values)
        return tensordict


def _replace_module_tensor(
    module: torch.nn.Module, key: NestedKey, old: torch.Tensor, new: torch.Tensor
) -> None:
    """Puts ``new`` where ``module`` holds ``old`` (at ``key``): a new Parameter, or the buffer itself."""
    *path, name = (key,) if isinstance(key, str) else key
    owner = module
    for part in path:
        owner = getattr(owner, part)
    if name in owner._parameters:
        owner._parameters[name] = torch.nn.Parameter(new, requires_grad=old.requires_grad)
    else:
        owner._buffers[name] = new


def search_like(
    vertex: VertexAdversaryModule,
    twin_min: TensorDictModuleBase,
    *,
    num_critics: int,
    alpha: AlphaSchedule,
) -> VertexAdversaryModule:
    """``vertex``'s search settings (strategy, keys, limits) on a min-of-critics module.

    The twin-critic losses (TD3, SAC) search ``min_i Q_i`` with the user's settings: this is
    the one place those settings are copied.
    """
    return VertexAdversaryModule(
        twin_min,
        Bounded(low=vertex.low.clone(), high=vertex.high.clone()),
        alpha=alpha,
        search=vertex.search,
        action_key=vertex.action_key,
        adversary_action_key=vertex.adversary_action_key,
        value_key=vertex.value_key,
        max_vertices=vertex.max_vertices,
        auto_max_vertices=vertex.auto_max_vertices,
        # one (state, vertex) pair runs every critic: the same memory budget in all
        max_memory_mb=vertex.max_memory_mb / num_critics,
        # the shortcuts factor one MLP's first layer; a min of critics is not one MLP
        factored=False,
        low_rank=False,
        screen=vertex.screen,
        screen_top_k=vertex.screen_top_k,
    )


class RobustTD3Loss(AlphaReader, TD3Loss):
    """TD3's twin-critic actor and critic losses in the NR-MDP, against a vertex or a learned adversary.

    With ``ā`` the adversary's action and ``mix(a, ā) = (1-α)·a + α·ā``:

    - value loss: each critic ``Q_i`` is trained on the action the env executed
      (:meth:`executed_action`, shared with :class:`~torchrl_robust.RobustDDPGLoss`) towards
      ``r + γ·(1 - terminated)·min_i Q_i'(s', mix(ã', ā'))`` (clipped double-Q), where
      ``ã' = clamp(π'(s') + clamp(ε, -c, c), low, high)``, ``ε ~ N(0, σ²)`` is TD3's
      target policy smoothing. The noise goes on the **protagonist's** target action
      before mixing, so the adversary answers the smoothed action (the executed action's
      smoothing noise is then ``(1-α)·ε``). ``ā'`` is the target adversary network's
      action (AR-TD3), or, for a vertex adversary (EAR-TD3), the vertex minimising
      ``min_i Q_i'(s', mix(ã', v))``: the search runs on the same clipped double-Q
      value as the TD target, so its value at the chosen vertex *is* the target's next
      value, with no extra critic call.
    - actor loss: ``-Q_1(s, mix(π(s), ā(s)))`` with ``ā`` held fixed, as TD3 uses Q1
      only; a vertex adversary searches ``argmin_v Q_1(s, mix(π(s), v))`` with Q1's
      live parameters detached (Danskin: the gradient of ``min_v Q_1``).

    Delayed actor and target updates are the caller's schedule (TorchRL's sota TD3:
    the actor loss and ``SoftUpdate.step()`` every ``policy_delay`` critic steps; see
    :class:`~torchrl_robust.algorithms.TD3`). With ``alpha=0`` and no adversary every
    output and gradient equals :class:`~torchrl.objectives.TD3Loss`'s (same noise draw).

    ``TD3Loss`` gives the critics fresh expanded parameters (``qvalue_network_params``,
    leading dim ``num_qvalue_nets``), so the ``qvalue_network`` module's own parameters
    are not the trained Q1. With ``tie_qvalue_network=True`` (default) the module's
    parameters are re-pointed at Q1's storage: the module you passed (a collector's
    vertex search, an evaluation attack, a checkpoint of ``critic.state_dict()``) then
    always holds the trained Q1 (``loss.to(device)`` moves Q1 and re-ties the module, so
    it moves too; a deepcopy re-ties its copy). Optimise ``qvalue_network_params`` (both
    critics), not the module's parameters (they receive no gradient). A module ties to one live
    loss: a second loss on it is refused (give it ``copy.deepcopy(critic)``).

    Args:
        actor_network: the protagonist policy, writing ``tensor_keys.action``.
        qvalue_network: the critic (duplicated into ``num_qvalue_nets`` critics), or a
            list of critics, as in :class:`~torchrl.objectives.TD3Loss`.

    Keyword Args:
        adversary: ``None`` (plain TD3, needs ``alpha=0``), a
            :class:`~torchrl_robust.VertexAdversaryModule` built on ``qvalue_network``
            (the first one, if a list; EAR-TD3), or an adversary actor writing
            ``tensor_keys.adversary_action`` (AR-TD3: its target copy gives ``ā'``;
            train it with :class:`ARTD3AdversaryLoss`).
        alpha: the mixing coefficient, or the run's shared :class:`~torchrl_robust.AlphaSchedule`.
            ``None``: the vertex adversary's schedule, or 0.1 with an adversary network, or 0.
        delay_adversary: keep a target copy of the adversary network (default ``True``).
        tie_qvalue_network: re-point ``qvalue_network``'s parameters at Q1's (see above).
        action_spec: the action box, as in ``TD3Loss``; with neither it nor ``bounds``, it
            is read from the actor's spec (:func:`action_spec_of`).
        bounds: the action box as ``(low, high)``, as in ``TD3Loss``.
        policy_noise: the smoothing noise's std, in action units as in ``TD3Loss``; a tensor
            gives one value per action dimension (registered as a buffer, so it follows the
            loss's device).
        noise_clip: the smoothing noise's clip, in the same units (a tensor too).
        actor_values_of_all_critics: ``True`` (default, as ``TD3Loss``): the actor loss runs every
            critic, for its metadata's ``state_action_value_actor`` (one row per critic).
            ``False``: with ``deactivate_vmap`` it runs Q1 only, the one its loss reads, and the
            metadata holds Q1's row; the loss and every gradient are the same to the bit, one
            critic forward cheaper per actor step (the trainers' setting: they log no actor Q).

    The other keyword arguments (``num_qvalue_nets``, ``loss_function``, ``delay_actor``,
    ``delay_qvalue``, ``gamma``, ``priority_key``, ``separate_losses``, ``reduction``,
    ``deactivate_vmap``, ``use_prioritized_weights``) are those of
    :class:`~torchrl.objectives.TD3Loss`.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, Actor, ValueOperator
        >>> from torchrl_robust import RobustTD3Loss, VertexAdversaryModule
        >>> n_obs, n_act = 4, 2
        >>> spec = Bounded(-torch.ones(n_act), torch.ones(n_act))
        >>> actor = Actor(MLP(in_features=n_obs, out_features=n_act, num_cells=[16]), spec=spec)
        >>> critic = ValueOperator(MLP(in_features=n_obs + n_act, out_features=1, num_cells=[16]),
        ...     in_keys=["observation", "action"], out_keys=["state_action_value"])
        >>> loss = RobustTD3Loss(actor, critic, adversary=VertexAdversaryModule(critic, spec, alpha=0.1))
        >>> loss.make_value_estimator(gamma=0.99)
        >>> data = TensorDict({
        ...     "observation": torch.randn(8, n_obs), "action": spec.rand((8,)),
        ...     ("next", "executed_action"): spec.rand((8,)),
        ...     ("next", "observation"): torch.randn(8, n_obs), ("next", "reward"): torch.randn(8, 1),
        ...     ("next", "done"): torch.zeros(8, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(8, 1, dtype=torch.bool)}, [8])
        >>> loss_value, meta = loss.loss_value(data)
        >>> meta["pred_value"].shape  # one row per critic
        torch.Size([2, 8])
        >>> loss_actor, _ = loss.loss_actor(data)
        >>> (loss_value + loss_actor).backward()
        >>> torch.equal(critic.module[0].weight, loss.qvalue_network_params["module", "0", "weight"][0])
        True
    """

    @dataclass
    class _AcceptedKeys(TD3Loss._AcceptedKeys):
        """Configurable keys, on top of :class:`~torchrl.objectives.TD3Loss`'s.

        Attributes:
            adversary_action (NestedKey): the adversary's action. Defaults to
                ``"adversary_action"``.
            executed_action (NestedKey): the action the env executed, as recorded by
                :class:`~torchrl_robust.ActionMixTransform`. Defaults to
                ``("next", "executed_action")``.
        """

        adversary_action: NestedKey = "adversary_action"
        executed_action: NestedKey = ("next", "executed_action")

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys

    adversary_network: TensorDictModule
    adversary_network_params: TensorDictParams
    target_adversary_network_params: TensorDictParams

    # the critics train on what the env executed: the DDPG loss's rule, not a copy of it
    executed_action = RobustDDPGLoss.executed_action

    def __init__(
        self,
        actor_network: TensorDictModule,
        qvalue_network: TensorDictModule | list[TensorDictModule],
        *,
        adversary: TensorDictModuleBase | None = None,
        alpha: float | AlphaSchedule | None = None,
        delay_adversary: bool = True,
        tie_qvalue_network: bool = True,
        action_spec: TensorSpec | None = None,
        bounds: tuple[float] | None = None,
        num_qvalue_nets: int = 2,
        policy_noise: float | torch.Tensor = 0.2,
        noise_clip: float | torch.Tensor = 0.5,
        loss_function: str = "smooth_l1",
        delay_actor: bool = True,
        delay_qvalue: bool = True,
        gamma: float | None = None,
        priority_key: str | None = None,
        separate_losses: bool = False,
        reduction: str | None = None,
        deactivate_vmap: bool = False,
        use_prioritized_weights: str | bool = "auto",
        actor_values_of_all_critics: bool = True,
    ) -> None:
        if tie_qvalue_network:
            check_untied(qvalue_network, type(self).__name__)
        for name, value in (("policy_noise", policy_noise), ("noise_clip", noise_clip)):
            if bool((torch.as_tensor(value) < 0).any()):
                raise ValueError(f"{name}={value} must be >= 0 (a std / a clip range in action units).")
        if action_spec is None and bounds is None:
            action_spec = (
                Bounded(low=adversary.low, high=adversary.high)
                if isinstance(adversary, VertexAdversaryModule)
                else action_spec_of(actor_network)
            )
        super().__init__(
            actor_network,
            qvalue_network,
            action_spec=action_spec,
            bounds=bounds,
            num_qvalue_nets=num_qvalue_nets,
            policy_noise=policy_noise,
            noise_clip=noise_clip,
            loss_function=loss_function,
            delay_actor=delay_actor,
            delay_qvalue=delay_qvalue,
            gamma=gamma,
            priority_key=priority_key,
            separate_losses=separate_losses,
            reduction=reduction,
            deactivate_vmap=deactivate_vmap,
            use_prioritized_weights=use_prioritized_weights,
        )
        for name, value in (("policy_noise", policy_noise), ("noise_clip", noise_clip)):
            if isinstance(value, torch.Tensor):  # a buffer, so that it moves with the loss
                delattr(self, name)
                self.register_buffer(name, value.detach().clone().to(self.max_action))
        self.delay_adversary = delay_adversary
        self.actor_values_of_all_critics = actor_values_of_all_critics
        self.__dict__["_target_vertex_search"] = None
        bind_adversary(
            self, adversary, critic=self.qvalue_network, alpha=alpha, delay_adversary=delay_adversary
        )
        vertex = self.vertex_adversary
        if vertex is not None:
            self.__dict__["_target_vertex_search"] = self._make_target_search(vertex)
        self.tie_qvalue_network = tie_qvalue_network
        if tie_qvalue_network:
            self._tie_qvalue_network()

    def _make_target_search(self, vertex: VertexAdversaryModule) -> VertexAdversaryModule:
        """The user's search settings, on ``min_i Q_i'`` (the TD target's clipped double-Q)."""
        twin_min = _MinOfCritics(
            self.qvalue_network,
            self.num_qvalue_nets,
            vertex.value_key,
            randomness=self.vmap_randomness,
            pseudo_vmap=self.deactivate_vmap,
        )
        return search_like(vertex, twin_min, num_critics=self.num_qvalue_nets, alpha=self.alpha_schedule)

    def _tie_qvalue_network(self) -> None:
        """Makes ``qvalue_network``'s own parameters and buffers views of Q1's storage.

        Registers the module as this loss's: ``__init__`` has refused one another live loss holds
        (:func:`check_untied`, before anything shared changes); a move or a deepcopy re-ties its own.
        """
        _TIED_TO[self.qvalue_network] = weakref.ref(self)
        q1 = self.qvalue_network_params.data[0]
        for key, tensor in TensorDict.from_module(self.qvalue_network).items(True, True):
            if key not in q1.keys(True, True):
                continue
            if tensor.shape != q1.get(key).shape:
                raise RuntimeError(f"cannot tie {key}: {tuple(tensor.shape)} vs {tuple(q1.get(key).shape)}")
            try:
                tensor.data = q1.get(key)  # the same Parameter object, now a view of Q1
            except RuntimeError:
                # ``.data =`` cannot change a tensor's type (``loss.to("meta")``, which leaves the module's
                # own tensors behind): the module gets a new Parameter (or buffer) on Q1's storage instead
                _replace_module_tensor(self.qvalue_network, key, tensor, q1.get(key))

    def __setstate__(self, state: dict) -> None:
        # a deepcopy holds a copy of the critic module whose tensors are copies, not views of the copied Q1
        # (TensorDictParams copy their storage apart), and TorchRL's cache of detached parameters (ours
        # too: the detached Q1) copied from the original's: drop the cache, tie the copy to its own Q1.
        # A shallow copy (copy.copy) shares the original's module and parameters: nothing to redo.
        nn.Module.__setstate__(self, state)  # named, not super(): RobustSACLoss shares this method
        self._erase_cache()
        if self.__dict__.get("tie_qvalue_network") and _TIED_TO.get(self.qvalue_network) is None:
            self._tie_qvalue_network()

    def _apply(self, fn, *args, **kwargs):
        # ``loss.to(device)`` / ``loss.double()``: the vertex modules are not submodules (they
        # hold the critic), so their bounds move here; Q1 is reallocated, so the tie is redone.
        out = super()._apply(fn, *args, **kwargs)
        for search in (self.__dict__.get("vertex_adversary"), self.__dict__.get("_target_vertex_search")):
            if search is not None:
                search._apply(fn, recurse=False)  # its own buffers (the box), as the DDPG loss does
        if self.__dict__.get("tie_qvalue_network"):
            self._tie_qvalue_network()
        return out

    # ------------------------------------------------------------------ config
    def set_keys(self, **kwargs) -> None:
        """As ``LossModule.set_keys``; refuses the root ``executed_action`` (stale by one step)."""
        if kwargs.get("executed_action") is not None:
            check_executed_action_key(kwargs["executed_action"])
        super().set_keys(**kwargs)

    @property
    def has_adversary_network(self) -> bool:
        """Whether the adversary is a learned network (AR-TD3)."""
        return "adversary_network_params" in self._modules

    def _set_in_keys(self):
        super()._set_in_keys()
        keys = set(self._in_keys)
        if self.has_adversary_network:
            keys |= set(self.adversary_network.in_keys)
            keys |= {unravel_key(("next", k)) for k in self.adversary_network.in_keys}
        self._in_keys = sorted(keys, key=str)

    def _observation_keys(self) -> list[NestedKey]:
        """What the actor, the critics and the adversary network read (actions excepted)."""
        keys = [*self.actor_network.in_keys, *self.qvalue_network.in_keys]
        if self.has_adversary_network:
            keys += list(self.adversary_network.in_keys)
        actions = {unravel_key(self.tensor_keys.action), unravel_key(self.tensor_keys.adversary_action)}
        return list(dict.fromkeys(k for k in keys if unravel_key(k) not in actions))

    @property
    @_cache_values
    def _cached_detached_adversary_params(self):
        return self.adversary_network_params.detach()

    @property
    @_cache_values
    def _cached_detached_q1_params(self):
        # views of the live Q1: optimiser steps show through, no gradient reaches it
        return self.qvalue_network_params.detach()[0]

    # ------------------------------------------------------------------ pieces
    def worst_vertex(
        self, tensordict: TensorDictBase, *, target: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The vertex adversary's answer to the action in ``tensordict`` and the value there.

        ``target=False``: ``argmin_v Q_1(s, mix(a, v))`` with Q1's live parameters detached
        (the actor loss's). ``target=True``: ``argmin_v min_i Q_i'(s, mix(a, v))`` on the
        target critics (the TD target's); the value is then the target's next value.
        Never carries gradients.
        """
        vertex = self.vertex_adversary
        if vertex is None:
            raise RuntimeError("worst_vertex needs a VertexAdversaryModule adversary (EAR-TD3).")
        with torch.no_grad():
            if not target:
                params = self._cached_detached_q1_params
                with params.to_module(self.qvalue_network, preserve_module_state=False):
                    return vertex.worst_vertex(tensordict)
            search = self._target_vertex_search
            search.search = vertex.search  # follows a change of the user's module
            search.critic.params = self.target_qvalue_network_params
            try:
                return search.worst_vertex(tensordict)
            finally:
                search.critic.params = None

    def adversary_action(self, tensordict: TensorDictBase, *, target: bool = False) -> torch.Tensor:
        """The adversary's action at the protagonist action already in ``tensordict`` (no gradient).

        A vertex adversary: :meth:`worst_vertex`. An adversary network: its target
        (``target=True``) or live parameters, detached. No adversary: the action itself.
        """
        if self.vertex_adversary is not None:
            return self.worst_vertex(tensordict, target=target)[0]
        if self.has_adversary_network:
            params = (
                self.target_adversary_network_params if target else self._cached_detached_adversary_params
            )
            name = "target_adversary" if target else "detached_adversary"
            with torch.no_grad(), bound_or_swapped(self, name, self.adversary_network, params) as adversary:
                td = tensordict.select(*self.adversary_network.in_keys, strict=False)
                return adversary(td).get(self.tensor_keys.adversary_action)
        return tensordict.get(self.tensor_keys.action).detach()

    def _bound_critics(self, which: str) -> tuple[nn.Module, ...] | None:
        """In a loop, per critic a copy of ``qvalue_network`` bound to a gradient-free set (:mod:`.bound`).

        ``which``: ``"target"`` (the target critics) or ``"detached"`` (the live ones, detached,
        as TorchRL's ``_cached_detach_qvalue_network_params``). ``None`` under vmap.
        """
        if not self.deactivate_vmap:
            return None
        params = self.target_qvalue_network_params if which == "target" else self.qvalue_network_params
        return bound_copies(self, f"{which}_critics", self.qvalue_network, params, per_entry=True)

    def _critics(
        self, td: TensorDictBase, params: TensorDictBase, bound: tuple[nn.Module, ...] | None = None
    ) -> torch.Tensor:
        """Each stacked critic's value, ``(len(params), *batch)`` (all of them: ``num_qvalue_nets``).

        TorchRL's ``vmap`` call, or with ``deactivate_vmap`` a loop over the critics: ``bound``'s
        modules where given (gradient-free parameters), else ``params``' entries swapped in one by
        one. Each critic runs on the same inputs with the same parameters as in ``TD3Loss``'s loop,
        which also stacks every output key: the values are its own to the bit.
        """
        net, key = self.qvalue_network, self.tensor_keys.state_action_value
        td = td.select(*net.in_keys, strict=False)
        if not self.deactivate_vmap:
            td = td.expand(params.batch_size[0], *td.batch_size)
            return self._vmap_qvalue_network00(td, params).get(key).squeeze(-1)
        return stacked_values(net, td, key, params, bound).squeeze(-1)

    def _clear_all_weakrefs(self, tensordict: TensorDictBase) -> None:
        self._clear_weakrefs(
            tensordict,
            "actor_network_params",
            "qvalue_network_params",
            "target_actor_network_params",
            "target_qvalue_network_params",
        )

    # ------------------------------------------------------------------ losses
    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Returns ``mean -Q_1(s, mix(π(s), ā(s)))`` with the adversary fixed, and metadata."""
        weights = self._maybe_get_priority_weight(tensordict)
        keys = self.tensor_keys
        td = tensordict.select(*self._observation_keys(), strict=False)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td = self.actor_network(td)
        if self._alpha > 0:
            adversary = self.adversary_action(td)
            td.set(keys.action, mix_actions(td.get(keys.action), adversary, self._alpha))
        # the loss on Q1 only, as TD3Loss's; the other critics for the metadata TD3Loss reports. In one vmap
        # call (TD3Loss's default: one batched kernel on a GPU) the backward also runs through them, carrying
        # zeros; with ``deactivate_vmap`` (a loop, faster on a CPU) they run without a graph instead, or not
        # at all when no one reads their values. Either way each critic runs as TD3Loss runs it, so the
        # numbers are its own to the bit (vmap over Q1 alone would round differently from vmap over both).
        params = self._cached_detach_qvalue_network_params
        if self.deactivate_vmap:
            bound = self._bound_critics("detached")
            q = self._critics(td, params[:1], bound and bound[:1])
            if self.actor_values_of_all_critics:
                with torch.no_grad():
                    others = self._critics(td.detach(), params[1:], bound and bound[1:])
                q = torch.cat([q, others])
        else:
            q = self._critics(td, params)
            q = q if self.actor_values_of_all_critics else q[:1]
        metadata = {"state_action_value_actor": q.detach()}
        loss_actor = self._reduce_loss(-q[0], tensordict=tensordict, weights=weights)
        self._clear_all_weakrefs(tensordict)
        return loss_actor, metadata

    def value_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Returns the twin critics' summed TD loss on the executed action, and metadata."""
        weights = self._maybe_get_priority_weight(tensordict)
        keys = self.tensor_keys
        tensordict = tensordict.clone(False)
        # drawn first, shaped like the stored action, exactly as TD3Loss does: same RNG stream
        act = tensordict.get(keys.action)
        noise = (torch.randn_like(act) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)
        with torch.no_grad():
            next_td = step_mdp(tensordict).select(*self._observation_keys(), strict=False)
            target_actor = self.target_actor_network_params
            with bound_or_swapped(self, "target_actor", self.actor_network, target_actor) as actor:
                next_td = actor(next_td)
            # smoothing on the protagonist's target action, before the mix: the adversary answers it
            next_action = (next_td.get(keys.action) + noise).clamp(self.min_action, self.max_action)
            next_td.set(keys.action, next_action)
            if self._alpha > 0 and self.vertex_adversary is not None:
                # the search evaluated min_i Q_i' at every vertex: no second critic call
                next_value = self.worst_vertex(next_td, target=True)[1].squeeze(-1)
            else:
                if self._alpha > 0:
                    next_adversary = self.adversary_action(next_td, target=True)
                    next_td.set(keys.action, mix_actions(next_action, next_adversary, self._alpha))
                targets = self.target_qvalue_network_params
                next_value = self._critics(next_td, targets, self._bound_critics("target")).min(0)[0]
        tensordict.set(("next", keys.state_action_value), next_value.unsqueeze(-1))

        qval_td = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        qval_td.set(keys.action, self.executed_action(tensordict).detach())
        current_qvalue = self._critics(qval_td, self.qvalue_network_params)
        target_value = self.value_estimator.value_estimate(tensordict).squeeze(-1)

        td_error = (current_qvalue - target_value).pow(2)
        loss_qval = distance_loss(
            current_qvalue, target_value.expand_as(current_qvalue), loss_function=self.loss_function
        ).sum(0)
        metadata = {
            "td_error": td_error,
            "next_state_value": next_value.detach(),
            "pred_value": current_qvalue.detach(),
            "target_value": target_value.detach(),
        }
        loss_qval = self._reduce_loss(loss_qval, tensordict=tensordict, weights=weights)
        self._clear_all_weakrefs(tensordict)
        return loss_qval, metadata

    # the names the trainer calls on every protagonist/critic loss
    def loss_value(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """:meth:`value_loss` (the trainer's name for the critic's loss)."""
        return self.value_loss(tensordict)

    def loss_actor(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """:meth:`actor_loss` (the trainer's name for the protagonist's loss)."""
        return self.actor_loss(tensordict)


class ARTD3AdversaryLoss(ARDDPGAdversaryLoss):
    """AR-TD3's adversary loss: minimises ``Q_1(s, mix(π(s), ā(s)))`` of the critic the TD3 loss trains.

    ``TD3Loss`` trains fresh expanded critic parameters, not the ``qvalue_network``
    module's own, so this loss reads Q1 from ``loss.qvalue_network_params`` (detached,
    live) at every call, whether or not the module is tied to it. Only the adversary
    receives gradients.

    Args:
        loss: the :class:`RobustTD3Loss` whose actor and Q1 the adversary plays against.
        adversary_network: the adversary policy, writing ``tensor_keys.adversary_action``
            (the one ``loss`` holds as its ``adversary``).

    Keyword Args:
        alpha: the mixing coefficient or schedule (default: ``loss.alpha_schedule``).
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, Actor, ValueOperator
        >>> from torchrl_robust import ARTD3AdversaryLoss, RobustTD3Loss
        >>> spec = Bounded(-torch.ones(2), torch.ones(2))
        >>> actor = Actor(MLP(in_features=4, out_features=2, num_cells=[16]), spec=spec)
        >>> adversary = Actor(MLP(in_features=4, out_features=2, num_cells=[16]), spec=spec,
        ...     out_keys=["adversary_action"])
        >>> critic = ValueOperator(MLP(in_features=6, out_features=1, num_cells=[16]),
        ...     in_keys=["observation", "action"], out_keys=["state_action_value"])
        >>> loss = RobustTD3Loss(actor, critic, adversary=adversary, alpha=0.1)
        >>> adversary_loss = ARTD3AdversaryLoss(loss, adversary)
        >>> adversary_loss.alpha_schedule is loss.alpha_schedule
        True
        >>> out = adversary_loss(TensorDict({"observation": torch.randn(8, 4)}, [8]))
        >>> out["loss_adversary"].backward()
        >>> all(p.grad is None for p in loss.qvalue_network_params.parameters())
        True
    """

    def __init__(
        self,
        loss: RobustTD3Loss,
        adversary_network: TensorDictModule,
        *,
        alpha: float | AlphaSchedule | None = None,
        reduction: str | None = None,
    ) -> None:
        if not isinstance(loss, RobustTD3Loss):
            raise TypeError(
                f"ARTD3AdversaryLoss needs the RobustTD3Loss it plays against, got {type(loss).__name__}; "
                "for a single critic use ARDDPGAdversaryLoss(actor, critic, adversary)."
            )
        check_held_adversary("ARTD3AdversaryLoss", loss, adversary_network)
        super().__init__(
            loss.actor_network,
            loss.qvalue_network,
            adversary_network,
            alpha=loss.alpha_schedule if alpha is None else alpha,
            reduction=reduction,
        )
        # not a submodule: the TD3 loss owns (and checkpoints) the critics
        self.__dict__["td3_loss"] = loss

    @property
    def _cached_detached_value_params(self):
        # Q1 as the TD3 loss trains it, not the qvalue_network module's own parameters
        return self.td3_loss._cached_detached_q1_params
