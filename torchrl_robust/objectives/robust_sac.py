"""SAC in the NR-MDP: the protagonist loss of AR-SAC and EAR-SAC, and AR-SAC's adversary loss.

Where Danskin's argument applies to a reparameterised sample
------------------------------------------------------------

The robust actor objective is ``J(θ) = E_{s, ε}[τ·log π_θ(a|s) - f(s, a)]`` with
``a = a_θ(s, ε)`` the reparameterised ``TanhNormal`` sample and

``f(s, a) = min_{v ∈ V} min_i Q_i(s, (1-α)·a + α·v)``,

``V`` the ``2^N`` vertices of the box and ``i`` the twin critics. Given the sample, ``f`` is a
minimum over the **finite** set ``V × {1, 2}`` of functions of ``a``, so (Danskin / the envelope
theorem for a finite minimum) ``f`` is differentiable at every ``a`` where the minimising pair
``(v*, i*)`` is unique and ``Q_{i*}`` is differentiable at ``mix(a, v*)``, with
``∇_a f = (1-α)·∇Q_{i*}(s, mix(a, v*))``: the gradient of the critic at the argmin vertex, the
vertex held fixed. That is what :meth:`RobustSACLoss.actor_loss` back-propagates (search without
gradients, then one differentiable critic call at ``v*``). A SiLU or tanh critic is smooth; a ReLU
critic (``run.py``'s default) is piecewise linear in its input, smooth off the finitely many kink
surfaces of its units, which are of measure zero too, so the next point covers them as it covers ties.

- *Almost everywhere in the sample.* Ties (two vertices, or the two critics, with equal value)
  happen on the surfaces ``{a : Q_i(s, mix(a, v)) = Q_j(s, mix(a, v'))}``, of measure zero in
  the action box for critics in general position, and so do a ReLU critic's kinks. The sample
  ``a`` has a density (a Gaussian pushed through ``tanh`` and an affine map, scale
  ``>= scale_lb > 0``), so a tie (or a kink) has probability zero and the per-sample envelope
  gradient exists for almost every ``ε``.
- *The expectation.* ``f`` is a minimum of finitely many Lipschitz functions, hence Lipschitz in
  ``a``, and ``a_θ(s, ε)`` is smooth in ``θ``; dominated convergence lets the gradient pass
  through ``E_ε``, so the mean of the per-sample gradients is an unbiased estimate of
  ``∇_θ E_ε[f(s, a_θ(s, ε))]``, the reparameterisation trick unchanged by the adversary.
- *The entropy term* ``τ·log π_θ(a|s)`` is the protagonist's own (the sample before mixing):
  the vertex is a deterministic function of ``(s, a)`` and adds no entropy.

Where it does not apply: ``search="sign"``, ``"auto"`` above its exhaustive limit (256 vertices,
where it searches by sign: Humanoid's 2^17) and the approximate ``screen`` pick a vertex that
need not be the argmin, so the gradient is that of ``min_i Q_i`` at the chosen vertex, an upper
bound of ``f``, not ``∇f``; a learned adversary (AR-SAC) is not a minimum over a set at all,
its action is a fixed input of the actor loss. The TD target carries no gradient, so it needs
no such argument.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey, expand_right, unravel_key
from torch import nn
from torchrl.data import TensorSpec
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from torchrl_robust.modules.alpha import AlphaReader, AlphaSchedule
from torchrl_robust.modules.ensemble import num_seeds_of
from torchrl_robust.modules.mixing import mix_actions
from torchrl_robust.objectives.adversary import ARDDPGAdversaryLoss, check_held_adversary
from torchrl_robust.objectives.bound import bound_copies, stacked_values
from torchrl_robust.objectives.robust_ddpg import bind_adversary, check_executed_action_key
from torchrl_robust.objectives.robust_td3 import RobustTD3Loss, _MinOfCritics, check_untied, search_like

__all__ = ["ARSACAdversaryLoss", "RobustSACLoss"]


class _LossTwinMin(_MinOfCritics):
    """``min_i Q_i`` with the parameters a SAC loss holds at each call (live detached, or target).

    Unlike the TD3 loss's target search (its parameters loaded for the call), this one reads
    them itself, so it can run outside the loss: it is the collector's search of EAR-SAC.
    """

    def __init__(self, loss: SACLoss, params_name: str) -> None:
        super().__init__(
            loss.qvalue_network,
            loss.num_qvalue_nets,
            loss.tensor_keys.state_action_value,
            randomness=loss.vmap_randomness,
            pseudo_vmap=loss.deactivate_vmap,
        )
        self.__dict__["loss"] = loss  # not registered: the loss owns (and checkpoints) the critics
        self.params_name = params_name

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.__dict__["params"] = getattr(self.loss, self.params_name)
        try:
            return super().forward(tensordict)
        finally:
            self.__dict__["params"] = None


class RobustSACLoss(AlphaReader, SACLoss):
    """SAC's twin-critic, entropy-regularised losses in the NR-MDP, against a vertex or a learned adversary.

    With ``ā`` the adversary's action, ``mix(a, ā) = (1-α)·a + α·ā`` and ``τ`` SAC's temperature:

    - value loss: each critic ``Q_i`` is trained on the action the env executed
      (:meth:`executed_action`, shared with :class:`~torchrl_robust.RobustDDPGLoss`) towards
      ``r + γ·(1 - terminated)·(min_i Q_i'(s', mix(a', ā')) - τ·log π(a'|s'))``, with
      ``a' ~ π(·|s')`` the protagonist's next sample and its **own** log-probability (the
      adversary adds no entropy). ``ā'`` is the target adversary network's action (AR-SAC) or,
      for a vertex adversary (EAR-SAC), the vertex minimising ``min_i Q_i'(s', mix(a', v))``:
      the search runs on the target twins' minimum, so its value at the chosen vertex is the
      target's next Q, with no extra critic call.
    - actor loss: ``τ·log π(a|s) - min_i Q_i(s, mix(a, ā))`` with ``a ~ π(·|s)`` reparameterised,
      the critics' live parameters detached (as in SAC and in the TD3 loss) and ``ā`` held fixed:
      the adversary network's action at ``s``, or the vertex minimising the live twins' minimum
      at the sampled ``a`` (Danskin's gradient, valid almost everywhere in the sample: see the
      module's notes).
    - temperature loss: SAC's, ``-log τ·(log π(a|s) + H̄)`` on the protagonist's sample.

    With ``alpha=0`` and no adversary every output and gradient equals
    :class:`~torchrl.objectives.SACLoss`'s (same random draws).

    **Two alphas.** ``loss.alpha`` (and the ``alpha=`` argument) is the NR-MDP mixing coefficient,
    as on every loss of this package. SAC's temperature keeps its TorchRL names where TorchRL
    reads them: the ``alpha_init`` / ``min_alpha`` / ``max_alpha`` / ``fixed_alpha`` arguments,
    the ``log_alpha`` parameter, and the ``"alpha"`` / ``"loss_alpha"`` entries of the output
    (so that α = 0 is ``SACLoss`` inside TorchRL's scripts); :attr:`temperature` is its value.

    **The trained critic.** ``SACLoss`` trains fresh expanded critic parameters
    (``qvalue_network_params``). With ``tie_qvalue_network=True`` (default) the
    ``qvalue_network`` module's own parameters are re-pointed at Q1's storage, as
    :class:`~torchrl_robust.RobustTD3Loss` does: the evaluation attack, the critic's calibration
    and a checkpoint of ``critic.state_dict()`` read the trained Q1. The searches of this loss
    (actor loss, TD target and :attr:`collection_adversary`, the collector's) read the twins
    from the loss at every call.

    A :class:`~torchrl_robust.modules.ensemble.StackedMLP` critic (seed-stacked training) gives
    every seed its own temperature: ``log_alpha`` then has one entry per seed.

    Args:
        actor_network: the stochastic protagonist (a ``ProbabilisticActor``, e.g. a ``TanhNormal``
            one from :func:`~torchrl_robust.modules.networks.make_stochastic_actor`).
        qvalue_network: the critic, duplicated into ``num_qvalue_nets`` critics.
        value_network: must be ``None`` (SAC v2; the state-value network of SAC v1 is not
            supported).

    Keyword Args:
        adversary: ``None`` (plain SAC, needs ``alpha=0``), a
            :class:`~torchrl_robust.VertexAdversaryModule` built on ``qvalue_network`` (EAR-SAC;
            its search settings are used, on the twins' minimum), or an adversary actor writing
            ``tensor_keys.adversary_action`` (AR-SAC: its target copy gives ``ā'``; train it with
            :class:`ARSACAdversaryLoss`).
        alpha: the mixing coefficient, or the run's shared :class:`~torchrl_robust.AlphaSchedule`.
            ``None``: the vertex adversary's schedule, or 0.1 with an adversary network, or 0.
        delay_adversary: keep a target copy of the adversary network (default ``True``).
        tie_qvalue_network: re-point ``qvalue_network``'s parameters at Q1's (see above).

    The other keyword arguments (``num_qvalue_nets``, ``loss_function``, ``alpha_init``,
    ``min_alpha``, ``max_alpha``, ``action_spec``, ``fixed_alpha``, ``target_entropy``,
    ``delay_actor``, ``delay_qvalue``, ``delay_value``, ``gamma``, ``priority_key``,
    ``separate_losses``, ``reduction``, ``skip_done_states``, ``deactivate_vmap``,
    ``use_prioritized_weights``, ``scalar_output_mode``) are those of
    :class:`~torchrl.objectives.SACLoss`; ``alpha_init`` to ``fixed_alpha`` are the temperature's.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_robust import RobustSACLoss, VertexAdversaryModule
        >>> from torchrl_robust.config import NetworkConfig
        >>> from torchrl_robust.modules.networks import make_critic, make_stochastic_actor
        >>> n_obs, n_act = 4, 2
        >>> spec = Bounded(-torch.ones(n_act), torch.ones(n_act))
        >>> net = NetworkConfig(actor_cells=[16], critic_cells=[16])
        >>> actor, critic = make_stochastic_actor(spec, net), make_critic(net)
        >>> data = TensorDict({
        ...     "observation": torch.randn(8, n_obs), "action": spec.rand((8,)),
        ...     ("next", "executed_action"): spec.rand((8,)),
        ...     ("next", "observation"): torch.randn(8, n_obs), ("next", "reward"): torch.randn(8, 1),
        ...     ("next", "done"): torch.zeros(8, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(8, 1, dtype=torch.bool)}, [8])
        >>> _ = critic(actor(data.select("observation").clone()))  # materialise the lazy layers
        >>> loss = RobustSACLoss(actor, critic, adversary=VertexAdversaryModule(critic, spec, alpha=0.1),
        ...     action_spec=spec)
        >>> loss.make_value_estimator(gamma=0.99)
        >>> out = loss(data)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_alpha', 'loss_qvalue']
        >>> loss.alpha, float(out["alpha"])  # the mixing coefficient; the output's is the temperature
        (0.1, 1.0)
        >>> (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        >>> torch.equal(critic.module[0].weight, loss.qvalue_network_params["module", "0", "weight"][0])
        True
    """

    @dataclass
    class _AcceptedKeys(SACLoss._AcceptedKeys):
        """Configurable keys, on top of :class:`~torchrl.objectives.SACLoss`'s.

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

    # SAC's temperature: SACLoss's own, over AlphaReader's (there the mixing coefficient)
    _alpha = SACLoss._alpha
    # the rules shared with the TD3 loss, not copies of them
    has_adversary_network = RobustTD3Loss.has_adversary_network
    adversary_action = RobustTD3Loss.adversary_action
    _cached_detached_adversary_params = RobustTD3Loss._cached_detached_adversary_params
    _tie_qvalue_network = RobustTD3Loss._tie_qvalue_network
    __setstate__ = RobustTD3Loss.__setstate__

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule | list[TensorDictModule],
        value_network: TensorDictModule | None = None,
        *,
        adversary: TensorDictModuleBase | None = None,
        alpha: float | AlphaSchedule | None = None,
        delay_adversary: bool = True,
        tie_qvalue_network: bool = True,
        num_qvalue_nets: int = 2,
        loss_function: str = "smooth_l1",
        alpha_init: float = 1.0,
        min_alpha: float | None = None,
        max_alpha: float | None = None,
        action_spec: TensorSpec | None = None,
        fixed_alpha: bool = False,
        target_entropy: str | float = "auto",
        delay_actor: bool = False,
        delay_qvalue: bool = True,
        delay_value: bool = True,
        gamma: float | None = None,
        priority_key: str | None = None,
        separate_losses: bool = False,
        reduction: str | None = None,
        skip_done_states: bool = False,
        deactivate_vmap: bool = False,
        use_prioritized_weights: str | bool = "auto",
        scalar_output_mode: str | None = None,
    ) -> None:
        if value_network is not None:
            raise ValueError(
                "RobustSACLoss is SAC v2 (twin critics, no state-value network): pass value_network=None; "
                "the TD target's V(s') is min_i Q_i'(s', mix(a', adversary)) - temperature · log π(a'|s')."
            )
        if isinstance(qvalue_network, list):
            raise TypeError(
                "RobustSACLoss takes one qvalue_network (duplicated into num_qvalue_nets critics), not a "
                "list: the adversary searches the critics the loss trains from that one module."
            )
        if tie_qvalue_network:
            check_untied(qvalue_network, type(self).__name__)
        if not callable(getattr(actor_network, "get_dist", None)) or not getattr(
            actor_network, "dist_sample_keys", None
        ):
            raise TypeError(
                f"RobustSACLoss needs a stochastic actor_network (a ProbabilisticActor whose sample and "
                f"log-probability SAC trains), got {type(actor_network).__name__} with no distribution; "
                "build it with torchrl_robust.modules.networks.make_stochastic_actor (a deterministic policy "
                "goes with RobustDDPGLoss / RobustTD3Loss)."
            )
        super().__init__(
            actor_network,
            qvalue_network,
            None,
            num_qvalue_nets=num_qvalue_nets,
            loss_function=loss_function,
            alpha_init=alpha_init,
            min_alpha=min_alpha,
            max_alpha=max_alpha,
            action_spec=action_spec,
            fixed_alpha=fixed_alpha,
            target_entropy=target_entropy,
            delay_actor=delay_actor,
            delay_qvalue=delay_qvalue,
            delay_value=delay_value,
            gamma=gamma,
            priority_key=priority_key,
            separate_losses=separate_losses,
            reduction=reduction,
            skip_done_states=skip_done_states,
            deactivate_vmap=deactivate_vmap,
            use_prioritized_weights=use_prioritized_weights,
            scalar_output_mode=scalar_output_mode,
        )
        self.num_seeds = num_seeds_of(qvalue_network)
        if self.num_seeds is not None:
            self._temperature_per_seed(self.num_seeds)
        self.delay_adversary = delay_adversary
        self.__dict__["_live_vertex_search"] = self.__dict__["_target_vertex_search"] = None
        bind_adversary(
            self, adversary, critic=self.qvalue_network, alpha=alpha, delay_adversary=delay_adversary
        )
        vertex = self.vertex_adversary
        if vertex is not None:
            for name, params in (
                ("_live", "_cached_detached_qvalue_params"),
                ("_target", "target_qvalue_network_params"),
            ):
                search = search_like(
                    vertex,
                    _LossTwinMin(self, params),
                    num_critics=self.num_qvalue_nets,
                    alpha=self.alpha_schedule,
                )
                self.__dict__[f"{name}_vertex_search"] = search
        self._set_in_keys()  # with the adversary network's inputs, now registered
        self.tie_qvalue_network = tie_qvalue_network
        if tie_qvalue_network:
            self._tie_qvalue_network()

    def _temperature_per_seed(self, num_seeds: int) -> None:
        """One ``log_alpha`` entry per seed: seed ``i``'s temperature is its own, as in a single run."""
        log_alpha = self.log_alpha.detach().expand(num_seeds).clone()
        del self.log_alpha
        if self.fixed_alpha:
            self.register_buffer("log_alpha", log_alpha)
        else:
            self.log_alpha = nn.Parameter(log_alpha)

    # state-dict entries whose leading dimension is the seed dimension (besides the networks')
    @property
    def seed_state_keys(self) -> tuple[str, ...]:
        """``("log_alpha",)`` for a seed-stacked loss (its temperatures), else ``()``."""
        return ("log_alpha",) if self.num_seeds is not None else ()

    def _apply(self, fn, *args, **kwargs):
        # the searches are not submodules (they hold the critic): their boxes move here; Q1 is
        # reallocated by a move, so the tie is redone
        out = super()._apply(fn, *args, **kwargs)
        for name in ("vertex_adversary", "_live_vertex_search", "_target_vertex_search"):
            search = self.__dict__.get(name)
            if search is not None:
                search._apply(fn, recurse=False)
        if self.__dict__.get("tie_qvalue_network"):
            self._tie_qvalue_network()
        return out

    # ------------------------------------------------------------------ config
    def set_keys(self, **kwargs) -> None:
        """As ``LossModule.set_keys``; refuses the root ``executed_action`` (stale by one step)."""
        if kwargs.get("executed_action") is not None:
            check_executed_action_key(kwargs["executed_action"])
        super().set_keys(**kwargs)

    def _set_in_keys(self):
        super()._set_in_keys()
        keys = self.tensor_keys
        # read from the batch when present (executed_action falls back to the stored mix), so a
        # keyword call (dispatch) passes them and td.select(*loss.in_keys) keeps them
        extra = {unravel_key(keys.adversary_action), unravel_key(keys.executed_action)}
        if self.has_adversary_network:
            for key in self.adversary_network.in_keys:
                extra |= {unravel_key(key), unravel_key(("next", key))}
        self._in_keys = sorted({unravel_key(k) for k in self._in_keys} | extra, key=str)

    @property
    def temperature(self) -> torch.Tensor:
        """SAC's temperature ``τ = exp(log_alpha)`` (detached; one per seed for a seed-stacked loss)."""
        return self._alpha

    @property
    def collection_adversary(self) -> TensorDictModuleBase | None:
        """What the collector's policy appends to the actor: the adversary these losses train against.

        For a vertex adversary, the search on the **live** twins' minimum (the actor loss's), read
        from this loss at every call; for an adversary network, that network; else ``None``.
        """
        if self.vertex_adversary is not None:
            return self._live_vertex_search
        return self.adversary_network if self.has_adversary_network else None

    def _temperature_for(self, log_prob: torch.Tensor) -> torch.Tensor:
        """``τ`` broadcastable to ``log_prob`` (a seed-stacked loss's ``[S]`` as ``[S, 1, …]``)."""
        temperature = self._alpha
        if temperature.ndim:
            temperature = temperature.reshape(*temperature.shape, *[1] * (log_prob.ndim - temperature.ndim))
        return temperature

    def _alpha_loss(self, log_prob: torch.Tensor) -> torch.Tensor:
        if self.target_entropy is None:
            return torch.zeros_like(log_prob)
        log_alpha = self.log_alpha
        if log_alpha.ndim:  # one per seed
            log_alpha = log_alpha.reshape(*log_alpha.shape, *[1] * (log_prob.ndim - log_alpha.ndim))
        return -log_alpha * (log_prob + self.target_entropy)

    # ------------------------------------------------------------------ pieces
    def executed_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The action the critics are trained on: what the env executed.

        As :meth:`RobustDDPGLoss.executed_action <torchrl_robust.RobustDDPGLoss.executed_action>`
        (whose ``self._alpha`` is the mixing coefficient; here it is the temperature): reads
        ``tensor_keys.executed_action``; without it, recomputes ``mix(action, adversary_action)``
        from the stored keys; with neither, ``action`` is used only when ``alpha == 0``.
        """
        keys, mix = self.tensor_keys, self.alpha
        executed = tensordict.get(keys.executed_action, None)
        if executed is not None:
            return executed
        action = tensordict.get(keys.action, None)
        if action is None:
            raise KeyError(
                f"the batch has neither {keys.executed_action!r} nor tensor_keys.action={keys.action!r}, "
                "so the critics have no action to train on: set_keys(action=..., executed_action=...)."
            )
        adversary = tensordict.get(keys.adversary_action, None)
        if adversary is not None:
            return mix_actions(action, adversary, mix)
        if mix == 0:
            return action
        raise KeyError(
            f"RobustSACLoss(alpha={mix}) found neither {keys.executed_action!r} nor "
            f"{keys.adversary_action!r} in the batch: the critics must train on the executed "
            "action; collect with ActionMixTransform or set_keys(executed_action=...)."
        )

    def worst_vertex(
        self, tensordict: TensorDictBase, *, target: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The vertex minimising ``min_i Q_i(s, mix(a, v))`` at the action in ``tensordict``, and that value.

        ``target=False``: the live critics, detached (the actor loss's and the collector's);
        ``target=True``: the target critics (the TD target's; the value is then its next Q).
        Never carries gradients.
        """
        vertex = self.vertex_adversary
        if vertex is None:
            raise RuntimeError("worst_vertex needs a VertexAdversaryModule adversary (EAR-SAC).")
        search = self._target_vertex_search if target else self._live_vertex_search
        search.search = vertex.search  # follows a change of the user's module
        with torch.no_grad():
            return search.worst_vertex(tensordict)

    def _twin_values(self, tensordict: TensorDictBase, which: str) -> torch.Tensor:
        """Each twin's ``state_action_value`` at ``tensordict``, stacked: ``(num_qvalue_nets, *batch, 1)``.

        ``which``: ``"target"``, ``"detached"`` (the live twins without gradient to their
        parameters, the actor's) or ``"live"``. SACLoss's vmap call; in a loop
        (``deactivate_vmap``), the copies bound to the gradient-free sets (:mod:`.bound`) or the
        live twins swapped in one by one: the same numbers as SACLoss's loop, to the bit.
        """
        if which == "target":  # only the set asked for: this runs three or four times an update
            params = self.target_qvalue_network_params
        elif which == "detached":
            params = self._cached_detached_qvalue_params
        else:
            params = self.qvalue_network_params
        key = self.tensor_keys.state_action_value
        if not self.deactivate_vmap:
            return self._vmap_qnetworkN0(tensordict, params).get(key)
        copies = None
        if which != "live":
            copies = bound_copies(self, f"{which}_critics", self.qvalue_network, params, per_entry=True)
        return stacked_values(self.qvalue_network, tensordict, key, params, copies)

    def _next_actions(self, next_tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """SAC's next sample and log-probability (``skip_done_states`` as in ``SACLoss``)."""
        keys = self.tensor_keys
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            if not self.skip_done_states:
                return compute_rsample_log_prob(self.actor_network.get_dist(next_tensordict))
            done = next_tensordict.get(keys.done)
            selected = (
                next_tensordict[~done.squeeze(-1)] if done is not None and done.any() else next_tensordict
            )
            next_action, log_prob = compute_rsample_log_prob(self.actor_network.get_dist(selected))
            if selected is not next_tensordict:
                mask = ~done.squeeze(-1)
                action_mask = expand_right(mask, (*mask.shape, *next_action.shape[mask.ndim :]))
                next_action = next_action.new_zeros(action_mask.shape).masked_scatter_(
                    action_mask, next_action
                )
                lp_mask = expand_right(mask, (*mask.shape, *log_prob.shape[mask.ndim :]))
                log_prob = log_prob.new_zeros(lp_mask.shape).masked_scatter_(lp_mask, log_prob)
            return next_action, log_prob

    def _robust_target(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The TD target and the next state's value ``min_i Q_i'(s', mix(a', ā')) - τ·log π(a'|s')``."""
        keys = self.tensor_keys
        tensordict = tensordict.clone(False)
        mix = self.alpha
        with torch.no_grad():
            next_tensordict = tensordict.get("next").copy()
            next_action, next_log_prob = self._next_actions(next_tensordict)
            next_tensordict.set(keys.action, next_action)
            if mix > 0 and self.vertex_adversary is not None:
                # the search evaluated min_i Q_i' at every vertex: no second critic call
                min_q = self.worst_vertex(next_tensordict, target=True)[1]
                if min_q.shape[-len(next_log_prob.shape) :] != next_log_prob.shape:
                    next_log_prob = next_log_prob.unsqueeze(-1)
                next_state_value = min_q - self._temperature_for(next_log_prob) * next_log_prob
            else:
                if mix > 0:
                    next_adversary = self.adversary_action(next_tensordict, target=True)
                    next_tensordict.set(keys.action, mix_actions(next_action, next_adversary, mix))
                # SACLoss's computation, op for op (α = 0 is SACLoss exactly)
                state_action_value = self._twin_values(next_tensordict, "target")
                if state_action_value.shape[-len(next_log_prob.shape) :] != next_log_prob.shape:
                    next_log_prob = next_log_prob.unsqueeze(-1)
                next_state_value = state_action_value - self._temperature_for(next_log_prob) * next_log_prob
                next_state_value = next_state_value.min(0)[0]
            tensordict.set(("next", self.value_estimator.tensor_keys.value), next_state_value)
            target_value = self.value_estimator.value_estimate(tensordict).squeeze(-1)
        return target_value, next_state_value

    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        return self._robust_target(tensordict)[0]

    # ------------------------------------------------------------------ losses
    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Returns ``mean τ·log π(a|s) - min_i Q_i(s, mix(a, ā))`` (``a`` sampled, ``ā`` fixed), metadata."""
        weights = self._maybe_get_priority_weight(tensordict)
        keys = self.tensor_keys
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            dist = self.actor_network.get_dist(tensordict)
            a_reparm, log_prob = compute_rsample_log_prob(dist)
        td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td_q.set(keys.action, a_reparm)
        mix = self.alpha
        if mix > 0:
            # the adversary answers the sampled action (held fixed: Danskin, see the module notes)
            adversary = self.adversary_action(td_q)
            td_q.set(keys.action, mix_actions(a_reparm, adversary, mix))
        min_q = self._twin_values(td_q, "detached").min(0)[0].squeeze(-1)
        if log_prob.shape != min_q.shape:
            raise RuntimeError(f"Losses shape mismatch: {log_prob.shape} and {min_q.shape}")
        loss_actor = self._temperature_for(log_prob) * log_prob - min_q
        loss_actor = self._reduce_loss(loss_actor, tensordict=tensordict, weights=weights)
        return loss_actor, {"log_prob": log_prob.detach(), "state_action_value_actor": min_q.detach()}

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Returns the twin critics' summed TD loss on the executed action, and metadata."""
        weights = self._maybe_get_priority_weight(tensordict)
        keys = self.tensor_keys
        target_value, next_state_value = self._robust_target(tensordict)
        qval_td = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        qval_td.set(keys.action, self.executed_action(tensordict).detach())
        pred_val = self._twin_values(qval_td, "live").squeeze(-1)
        td_error = abs(pred_val - target_value)
        loss_qval = distance_loss(
            pred_val, target_value.expand_as(pred_val), loss_function=self.loss_function
        ).sum(0)
        loss_qval = self._reduce_loss(loss_qval, tensordict=tensordict, weights=weights)
        metadata = {
            "td_error": td_error.detach().max(0)[0],
            "pred_value": pred_val.detach(),
            "target_value": target_value.detach(),
            "next_state_value": next_state_value.detach().squeeze(-1),
        }
        return loss_qval, metadata

    def loss_temperature(
        self, log_prob: torch.Tensor, tensordict: TensorDictBase | None = None
    ) -> torch.Tensor:
        """SAC's temperature loss on the actor loss's ``log_prob`` (its metadata), reduced like the others."""
        weights = None if tensordict is None else self._maybe_get_priority_weight(tensordict)
        return self._reduce_loss(self._alpha_loss(log_prob), tensordict=tensordict, weights=weights)

    # the names the trainer calls on every protagonist/critic loss
    def loss_value(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """:meth:`qvalue_v2_loss` (the trainer's name for the critics' loss)."""
        return self.qvalue_v2_loss(tensordict)

    def loss_actor(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """:meth:`actor_loss` (the trainer's name for the protagonist's loss)."""
        return self.actor_loss(tensordict)


class ARSACAdversaryLoss(ARDDPGAdversaryLoss):
    """AR-SAC's adversary loss: minimises ``min_i Q_i(s, mix(a, ā(s)))``, ``a ~ π(·|s)``, on SAC's twins.

    The adversary plays against the protagonist's stochastic policy: ``a`` is a sample of it
    (detached), and the critics are the twins the SAC loss trains (its live parameters, detached,
    read at every call), the minimum the protagonist's actor loss ascends. Only the adversary
    receives gradients.

    Args:
        loss: the :class:`RobustSACLoss` whose actor and critics the adversary plays against.
        adversary_network: the adversary policy, writing ``tensor_keys.adversary_action``
            (the one ``loss`` holds as its ``adversary``).

    Keyword Args:
        alpha: the mixing coefficient or schedule (default: ``loss.alpha_schedule``).
        reduction: ``"mean"`` (default), ``"sum"`` or ``"none"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_robust import ARSACAdversaryLoss, RobustSACLoss
        >>> from torchrl_robust.config import NetworkConfig
        >>> from torchrl_robust.modules.networks import make_actor, make_critic, make_stochastic_actor
        >>> spec = Bounded(-torch.ones(2), torch.ones(2))
        >>> net = NetworkConfig(actor_cells=[16], critic_cells=[16])
        >>> actor, critic = make_stochastic_actor(spec, net), make_critic(net)
        >>> adversary = make_actor(spec, net, out_key="adversary_action")
        >>> td = TensorDict({"observation": torch.randn(8, 4)}, [8])
        >>> _ = critic(actor(td.clone())), adversary(td.clone())  # materialise the lazy layers
        >>> loss = RobustSACLoss(actor, critic, adversary=adversary, alpha=0.1, action_spec=spec)
        >>> adversary_loss = ARSACAdversaryLoss(loss, adversary)
        >>> out = adversary_loss(td)
        >>> out["loss_adversary"].backward()
        >>> all(p.grad is None for p in loss.qvalue_network_params.parameters())
        True
        >>> any(p.grad is not None for p in adversary.parameters())
        True
    """

    def __init__(
        self,
        loss: RobustSACLoss,
        adversary_network: TensorDictModule,
        *,
        alpha: float | AlphaSchedule | None = None,
        reduction: str | None = None,
    ) -> None:
        if not isinstance(loss, RobustSACLoss):
            raise TypeError(
                f"ARSACAdversaryLoss needs the RobustSACLoss it plays against, got {type(loss).__name__}; "
                "for a single critic and a deterministic protagonist use ARDDPGAdversaryLoss(actor, critic, "
                "adversary)."
            )
        check_held_adversary("ARSACAdversaryLoss", loss, adversary_network)
        super().__init__(
            loss.actor_network,
            loss.qvalue_network,
            adversary_network,
            alpha=loss.alpha_schedule if alpha is None else alpha,
            reduction=reduction,
        )
        # not a submodule: the SAC loss owns (and checkpoints) the critics
        self.__dict__["sac_loss"] = loss

    def adversary_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Returns ``mean min_i Q_i(s, mix(a, ā(s)))`` with ``a ~ π(·|s)`` (to minimise) and metadata."""
        keys, sac = self.tensor_keys, self.sac_loss
        td = tensordict.select(*self.in_keys, strict=False).detach()
        with (
            torch.no_grad(),
            set_exploration_type(ExplorationType.RANDOM),
            self._cached_detached_actor_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            action = self.actor_network.get_dist(td.clone(False)).rsample()
        with self.adversary_network_params.to_module(self.adversary_network, preserve_module_state=False):
            adversary = self.adversary_network(td.clone(False)).get(keys.adversary_action)
        td_q = td.select(*sac.qvalue_network.in_keys, strict=False)
        td_q.set(sac.tensor_keys.action, mix_actions(action, adversary, self._alpha))
        q = sac._twin_values(td_q, "detached").min(0)[0].squeeze(-1)
        loss = self._reduce_loss(q)
        return loss, {"adversary_value": q.detach().mean()}
