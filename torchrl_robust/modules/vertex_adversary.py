"""EAR-DDPG's adversary: the worst vertex of the action box under the critic."""

from __future__ import annotations

from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP

from torchrl_robust._specs import bounded_action_spec
from torchrl_robust.modules.alpha import AlphaReader, AlphaSchedule, as_alpha_schedule
from torchrl_robust.modules.ensemble import num_seeds_of
from torchrl_robust.modules.mixing import mix_actions

__all__ = ["SEARCH_STRATEGIES", "VertexAdversaryModule"]

#: The vertex searches :class:`VertexAdversaryModule` runs (``search=``).
SEARCH_STRATEGIES = ("exhaustive", "sign", "auto")
SearchStrategy = Literal["exhaustive", "sign", "auto"]
OUT_OF_BOX = ("clip", "error")

# Fallback memory estimate for one (state, vertex) pair when the critic has no
# nn.Linear layer to read widths from.
_DEFAULT_BYTES_PER_PAIR = 4096


class VertexAdversaryModule(AlphaReader, TensorDictModuleBase):
    """Finds the worst adversarial action at a vertex of the action box (EAR-DDPG).

    For every state ``s`` and protagonist action ``a`` it returns

    ``ā* = argmin_{v ∈ V} Q(s, (1-α)·a + α·v)``, with ``V = {low_1, high_1} × … × {low_N, high_N}``

    where the bounds are read from ``action_spec`` (asymmetric boxes work). The
    module has no parameters of its own: it holds the critic as a registered
    submodule, so multi-process collectors ship the critic's weights with it, and
    running it while a loss has loaded target parameters into that critic
    searches on the target critic.

    Search strategies:

    - ``"exhaustive"``: all ``2^N`` vertices in batched critic calls (no Python
      loop over vertices). Calls are chunked so the extra memory stays under
      ``max_memory_mb``; chunking never changes the chosen vertex. Refused above
      ``max_vertices`` vertices.
    - ``"sign"``: the first-order vertex ``v_i = low_i if ∂Q/∂a_i > 0 else high_i``,
      the gradient taken at the protagonist's action (one forward and one
      backward pass, any ``N``; an FGSM step in action space).
    - ``"auto"``: exhaustive up to ``auto_max_vertices`` vertices (default 256,
      i.e. ``N <= 8``: Hopper, Walker2d, HalfCheetah, Ant), sign beyond (Humanoid).

    A :class:`~torchrl_robust.modules.ensemble.SeedEnsemble` critic (seed-vectorised
    training) is searched for all seeds at once: inputs then carry the seed dimension
    first, and seed ``i``'s states are searched on critic ``i`` only (exhaustive or
    sign; the factored, low-rank and screened evaluators read one critic's weights and
    are refused).

    The search never builds an autograd graph into the critic's parameters and
    its output carries no gradient. Ties go to the lowest vertex index, where
    vertex ``k`` takes ``high_i`` in dimension ``i`` if bit ``i`` of ``k`` is set.

    Args:
        critic: a ``ValueOperator``-style module reading observation keys and
            ``action_key``, writing ``value_key``.
        action_spec: the ``Bounded`` action spec (or a ``Composite`` holding it
            under ``action_key``, e.g. ``env.full_action_spec``).
        alpha: the NR-MDP mixing coefficient in ``[0, 1]``, or the run's shared
            :class:`~torchrl_robust.AlphaSchedule` (read at every call).
        search: ``"exhaustive"``, ``"sign"`` or ``"auto"``.

    Keyword Args:
        action_key: the protagonist action the module reads; must be one of the
            critic's ``in_keys``. Defaults to ``"action"``.
        adversary_action_key: where the adversarial vertex is written.
            Defaults to ``"adversary_action"``.
        value_key: the critic's output key. Defaults to ``"state_action_value"``.
        min_value_key: if set, the critic value at the chosen vertex is written
            there too (for logging and for TD targets). Defaults to ``None``.
        max_vertices: exhaustive search refuses more vertices than this
            (default 4096, i.e. ``N <= 12``).
        auto_max_vertices: the ``"auto"`` threshold (default 256).
        max_memory_mb: budget for the intermediate activations of one chunk of
            exhaustive search (default 256 MiB, estimated from the critic's
            ``nn.Linear`` widths).
        factored: share the critic's state-dependent first-layer work across
            vertices (exact: the first layer of ``W·[s; a]`` is ``W_s·s + W_a·a``, and
            ``W_a·mix(a, v)`` splits into a per-state and a per-vertex term). ``None``
            (default) uses it when the critic is a TorchRL ``MLP`` and there are at
            least 64 vertices: measured on a 2-core CPU (400-300 critic, batch 128) it
            is 1.3× slower at N=3 (the broadcast add costs more than the tiny
            first-layer matmul it replaces) and 3-7% faster at N=6-8.
        low_rank: for a ReLU critic (``MLP`` whose first activation is ``nn.ReLU``),
            evaluate the second layer for all vertices as a rank-N update plus an
            exact correction on the few first-layer units whose sign can flip inside
            the α-box (exact: units active for every vertex are linear in ``v``,
            units inactive for every vertex are 0): about ``(N + F)/H1`` of the
            second layer's FLOPs, F being the flip-prone units (40-70 of 400 here).
            Measured (2-core CPU, 400-300 ReLU critic, batch 128): 0.3× the speed of
            the plain search at N=3 (fixed costs dominate), 1.0× at N=6, 1.9× at N=8.
            ``None`` (default): on when applicable and there are at least 128 vertices.
        screen: ``"bf16"`` screens all vertices with the critic under bfloat16 autocast,
            then re-evaluates the ``screen_top_k`` best in float32 and returns the best of
            those. **Approximate** (the exact argmin is missed when bf16 ranks it below
            the top k): off by default; its agreement rate with exhaustive search is
            measured by ``benchmarks/vertex_screen.py``.
        screen_top_k: candidates re-checked in float32 (default 2).
        out_of_box: what to do with a protagonist action outside the box (exploration
            noise without clipping, e.g. TorchRL's ``OrnsteinUhlenbeckProcessModule(...,
            safe=False)``). ``"clip"`` (default) searches at the action clipped into the
            box, which is what the env runs: :class:`~torchrl_robust.ActionMixTransform`
            clips the protagonist's action before mixing, and MuJoCo clamps ``ctrl`` to its
            range, so the searched mix is the executed one. ``"error"`` refuses such an
            action, for pipelines that must never produce one.

    Examples:
        >>> import torch
        >>> from torch import nn
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, ValueOperator
        >>> from torchrl_robust import VertexAdversaryModule
        >>> _ = torch.manual_seed(0)
        >>> spec = Bounded(low=torch.tensor([-1.0, 0.0, -0.4]), high=torch.tensor([1.0, 2.0, 0.4]))
        >>> critic = ValueOperator(
        ...     MLP(in_features=4 + 3, out_features=1, num_cells=[32, 32]),
        ...     in_keys=["observation", "action"], out_keys=["state_action_value"])
        >>> adv = VertexAdversaryModule(critic, spec, alpha=0.1, min_value_key="adversary_value")
        >>> td = TensorDict({"observation": torch.randn(5, 4), "action": spec.rand((5,))}, [5])
        >>> td = adv(td)
        >>> td["adversary_action"].shape
        torch.Size([5, 3])
        >>> v = td["adversary_action"]
        >>> bool(((v == spec.space.low) | (v == spec.space.high)).all())
        True
        >>> td["adversary_value"].shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        critic: TensorDictModuleBase,
        action_spec: TensorSpec,
        alpha: float | AlphaSchedule = 0.1,
        search: SearchStrategy = "exhaustive",
        *,
        action_key: NestedKey = "action",
        adversary_action_key: NestedKey = "adversary_action",
        value_key: NestedKey = "state_action_value",
        min_value_key: NestedKey | None = None,
        max_vertices: int = 4096,
        auto_max_vertices: int = 256,
        max_memory_mb: float = 256.0,
        factored: bool | None = None,
        low_rank: bool | None = None,
        screen: str | None = None,
        screen_top_k: int = 2,
        out_of_box: Literal["clip", "error"] = "clip",
    ) -> None:
        super().__init__()
        if out_of_box not in OUT_OF_BOX:
            raise ValueError(f"out_of_box={out_of_box!r} is not one of {OUT_OF_BOX}.")
        self.out_of_box = out_of_box
        spec = bounded_action_spec(action_spec, action_key)
        critic_in_keys = list(getattr(critic, "in_keys", []))
        if action_key not in critic_in_keys:
            raise KeyError(
                f"action_key={action_key!r} is not among the critic's in_keys {critic_in_keys}: "
                "the vertex search writes the mixed action where the critic reads it; set "
                "action_key to the critic's action input."
            )
        low, high = self._box_from_spec(spec)
        self.critic = critic
        self.register_buffer("low", low)
        self.register_buffer("high", high)
        self.action_key = action_key
        self.adversary_action_key = adversary_action_key
        self.value_key = value_key
        self.min_value_key = min_value_key
        self.observation_keys = [k for k in critic_in_keys if k != action_key]
        self.in_keys = critic_in_keys
        self.out_keys = [adversary_action_key] + ([min_value_key] if min_value_key else [])
        if max_vertices < 1 or auto_max_vertices < 1:
            raise ValueError(
                f"max_vertices={max_vertices} and auto_max_vertices={auto_max_vertices} must be >= 1."
            )
        self.max_vertices = int(max_vertices)
        self.auto_max_vertices = int(auto_max_vertices)
        if not max_memory_mb > 0:
            raise ValueError(f"max_memory_mb={max_memory_mb} must be positive.")
        self.max_memory_mb = float(max_memory_mb)
        # S for a seed-stacked critic: the leading dimension is kept apart from the states
        self.num_seeds = num_seeds_of(critic)
        if self.num_seeds is not None and (factored or low_rank or screen is not None):
            raise ValueError(
                f"factored={factored}, low_rank={low_rank}, screen={screen!r}: these evaluators read one "
                "critic's weights and do not apply to a SeedEnsemble critic; leave them at their defaults."
            )
        # per seed: the stacked critic's template has one seed's widths
        self._bytes_per_pair = self._estimate_bytes_per_pair(getattr(critic, "template", critic))
        can_factor = (
            self.num_seeds is None
            and isinstance(getattr(critic, "module", None), MLP)
            and isinstance(critic.module[0], nn.Linear)
        )
        if factored and not can_factor:
            raise ValueError(
                "factored=True needs a critic whose module is a torchrl.modules.MLP reading its in_keys "
                f"(got {type(getattr(critic, 'module', critic)).__name__}); use factored=None or False."
            )
        if factored is None:
            factored = can_factor and 2 ** int(self.low.shape[-1]) >= 64
        layers = list(critic.module) if can_factor else []
        can_low_rank = (
            len(layers) >= 3 and isinstance(layers[1], nn.ReLU) and isinstance(layers[2], nn.Linear)
        )
        if low_rank and not can_low_rank:
            raise ValueError(
                "low_rank=True needs a torchrl.modules.MLP critic whose first activation is nn.ReLU "
                "(network.critic_activation=relu); use low_rank=None or False."
            )
        if low_rank is None:
            low_rank = can_low_rank and 2 ** int(self.low.shape[-1]) >= 128
        self.low_rank = bool(low_rank)
        self.factored = bool(factored) or self.low_rank
        if screen not in (None, "bf16"):
            raise ValueError(f"screen={screen!r} is not one of [None, 'bf16'].")
        if screen_top_k < 1:
            raise ValueError(f"screen_top_k={screen_top_k} must be >= 1.")
        self.screen = screen
        self.screen_top_k = int(screen_top_k)
        self.alpha_schedule = as_alpha_schedule(alpha)
        self.search = search

    @classmethod
    def from_loss(
        cls,
        loss: nn.Module,
        action_spec: TensorSpec,
        alpha: float | AlphaSchedule = 0.1,
        search: SearchStrategy = "exhaustive",
        *,
        reduce: Literal["min", "first"] | int = "min",
        target: bool = False,
        **kwargs,
    ) -> VertexAdversaryModule:
        """The search on the critic a TorchRL loss trains (``SACLoss``, ``TD3Loss``, ``REDQLoss``, ...).

        Those losses optimise their own copies of the critic's parameters, so a module
        built on the critic you passed them searches its initial weights. This one reads
        the loss's parameters at every call (:class:`~torchrl_robust.modules.LossCritic`):
        ``reduce="min"`` (default) searches ``min_i Q_i``, ``"first"`` Q1 alone.
        ``kwargs`` are this class's keyword arguments.

        Examples:
            >>> import torch
            >>> from torchrl.data import Bounded
            >>> from torchrl.modules import MLP, Actor, ValueOperator
            >>> from torchrl.objectives import TD3Loss
            >>> spec = Bounded(-torch.ones(2), torch.ones(2))
            >>> actor = Actor(MLP(in_features=3, out_features=2, num_cells=[8]), spec=spec)
            >>> critic = ValueOperator(MLP(in_features=5, out_features=1, num_cells=[8]),
            ...     in_keys=["observation", "action"])
            >>> loss = TD3Loss(actor, critic, action_spec=spec)
            >>> adversary = VertexAdversaryModule.from_loss(loss, spec, alpha=0.1, reduce="first")
            >>> adversary.critic.num_critics
            2
        """
        from torchrl_robust.modules.loss_critic import LossCritic

        critic = LossCritic(loss, reduce=reduce, target=target, value_key=kwargs.pop("value_key", None))
        return cls(critic, action_spec, alpha, search, value_key=critic.value_key, **kwargs)

    # ------------------------------------------------------------------ config
    @staticmethod
    def _box_from_spec(spec) -> tuple[torch.Tensor, torch.Tensor]:
        low, high = spec.space.low, spec.space.high
        n = low.shape[-1] if low.ndim else 1
        low, high = low.reshape(-1, n), high.reshape(-1, n)
        # A batched env's spec repeats the box per sub-env: all rows must agree.
        if not (torch.equal(low, low[:1].expand_as(low)) and torch.equal(high, high[:1].expand_as(high))):
            raise ValueError(
                "the action spec's bounds differ across its batch dimensions: pass the unbatched "
                "leaf spec (e.g. env.full_action_spec_unbatched['action'])."
            )
        return low[0].clone(), high[0].clone()

    @staticmethod
    def _estimate_bytes_per_pair(critic: nn.Module) -> int:
        linears = [m for m in critic.modules() if isinstance(m, nn.Linear)]
        if not linears:
            return _DEFAULT_BYTES_PER_PAIR
        # input row + pre- and post-activation of each layer, float32
        width = linears[0].in_features + 2 * sum(m.out_features for m in linears)
        return 4 * width

    @property
    def search(self) -> str:
        """The search strategy name as configured (``"exhaustive"``, ``"sign"`` or ``"auto"``)."""
        return self._search

    @search.setter
    def search(self, value: str) -> None:
        if value not in SEARCH_STRATEGIES:
            raise ValueError(f"search={value!r} is not one of {SEARCH_STRATEGIES}.")
        if value == "exhaustive" and self.num_vertices > self.max_vertices:
            raise ValueError(
                f"search='exhaustive' over {self.num_vertices} vertices (N={self.action_dim}) "
                f"exceeds max_vertices={self.max_vertices}: use search='sign' (first-order "
                "vertex, any N) or search='auto', or raise max_vertices."
            )
        self._search = value

    @property
    def action_dim(self) -> int:
        """N, the number of action dimensions."""
        return self.low.shape[-1]

    @property
    def num_vertices(self) -> int:
        """2^N, the number of vertices of the action box."""
        return 2**self.action_dim

    @property
    def resolved_search(self) -> str:
        """The strategy actually run: ``"auto"`` resolved to ``"exhaustive"`` or ``"sign"``."""
        if self._search == "auto":
            return "exhaustive" if self.num_vertices <= self.auto_max_vertices else "sign"
        return self._search

    def vertices(self) -> torch.Tensor:
        """All ``2^N`` vertices as ``(2^N, N)``: vertex ``k`` has ``high_i`` iff bit ``i`` of ``k`` is 1."""
        n = self.action_dim
        k = torch.arange(2**n, device=self.low.device)
        bits = (k.unsqueeze(-1) >> torch.arange(n, device=self.low.device)) & 1
        return torch.where(bits.bool(), self.high, self.low)

    # ------------------------------------------------------------------ search
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Writes ``adversary_action_key`` (and ``min_value_key``) into ``tensordict``."""
        adversary, value = self.worst_vertex(tensordict)
        tensordict.set(self.adversary_action_key, adversary)
        if self.min_value_key is not None:
            tensordict.set(self.min_value_key, value)
        return tensordict

    def worst_vertex(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns the adversarial vertex (``batch + (N,)``) and the critic there (``batch + (1,)``).

        The value is ``Q(s, mix(a, v*))`` as computed in the search, so a TD target can
        use it without calling the critic again.
        """
        missing = [k for k in self.in_keys if k not in tensordict.keys(True, True)]
        if missing:
            raise KeyError(
                f"VertexAdversaryModule needs {missing} in the input tensordict (in_keys="
                f"{self.in_keys}); run the actor first so that {self.action_key!r} is written."
            )
        action = tensordict.get(self.action_key)
        batch_shape = action.shape[:-1]
        # one row of states, (n,), or one per seed, (S, n), for a seed-stacked critic
        lead = () if self.num_seeds is None else (self.num_seeds,)
        if lead and (not batch_shape or batch_shape[0] != self.num_seeds):
            raise ValueError(
                f"the critic is a SeedEnsemble of {self.num_seeds} seeds but the action has batch shape "
                f"{list(batch_shape)}: its leading dimension must be the seed dimension."
            )
        flat_action = action.detach().reshape(*lead, -1, self.action_dim)
        obs = tensordict.select(*self.observation_keys).detach()
        if not torch.compiler.is_compiling():  # data-dependent checks would break a compiled graph
            self._check_inputs(obs, flat_action)
        if self.out_of_box == "clip":
            # the env runs the clipped action (ActionMixTransform clips before mixing)
            flat_action = flat_action.clamp(self.low.to(flat_action), self.high.to(flat_action))
        if obs.batch_dims > len(lead):
            obs = obs.reshape(*lead, -1)
        else:
            obs = obs.unsqueeze(len(lead))
        if obs.batch_size[-1] != flat_action.shape[-2]:
            obs = obs.expand(*lead, flat_action.shape[-2])
        if self.resolved_search == "exhaustive":
            adversary, value = self._exhaustive(obs, flat_action)
        else:
            adversary, value = self._sign(obs, flat_action)
        return adversary.reshape(*batch_shape, self.action_dim), value.reshape(*batch_shape, 1)

    def _check_inputs(self, obs: TensorDictBase, action: torch.Tensor) -> None:
        """A NaN state has no worst vertex, nor (with ``out_of_box="error"``) an action outside the box."""
        bad_obs = [
            k for k, v in obs.items(True, True) if v.is_floating_point() and not torch.isfinite(v).all()
        ]
        if bad_obs or not torch.isfinite(action).all():
            raise ValueError(
                f"VertexAdversaryModule got non-finite input ({bad_obs or [self.action_key]}): the "
                "critic's argmin is meaningless there; look for NaN/inf observations or actions upstream."
            )
        if self.out_of_box == "clip":
            return
        slack = 1e-5 * (self.high - self.low).clamp_min(1.0)
        if ((action < self.low - slack) | (action > self.high + slack)).any():
            worst = float(torch.maximum(self.low - action, action - self.high).max())
            raise ValueError(
                f"VertexAdversaryModule got a protagonist action outside the action box (by up to "
                f"{worst:.3g}; box low={self.low.tolist()}, high={self.high.tolist()}): mixing it with a "
                "vertex leaves the box. Clip the action (TanhModule, or AdditiveGaussianModule(safe=True)), "
                "or let the search clip it as the env does (out_of_box='clip', the default)."
            )

    def _critic_value(self, obs: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
        td = obs.clone(False)
        td.set(self.action_key, action)
        return self.critic(td).get(self.value_key).squeeze(-1)

    def _factored_evaluator(self, obs: TensorDictBase, action: torch.Tensor, vertices: torch.Tensor):
        """``q(s0, s1, v0, v1)`` for a chunk, sharing the first layer's state term across vertices.

        ``W·[x_1; …; a] + b = Σ W_i·x_i + (1-α)·W_a·a + b  +  α·W_a·v``: the first part
        is computed once per state, the second once per vertex, and a broadcast add
        replaces the first-layer matmul over all (state, vertex) pairs.
        """
        layers = list(self.critic.module)
        first = layers[0]
        weight, offset = first.weight, 0
        state_term = first.bias if first.bias is not None else weight.new_zeros(weight.shape[0])
        w_action = None
        for key in self.critic.in_keys:
            width = self.action_dim if key == self.action_key else obs.get(key).shape[-1]
            w = weight[:, offset : offset + width]
            offset += width
            if key == self.action_key:
                w_action = w
            else:
                state_term = state_term + obs.get(key) @ w.T
        state_term = state_term + (1 - self._alpha) * (action @ w_action.T)
        vertex_term = self._alpha * (vertices @ w_action.T)
        if self.low_rank:
            return self._low_rank_evaluator(layers, state_term, vertex_term, w_action, vertices)

        def q(s0: int, s1: int, v0: int, v1: int) -> torch.Tensor:
            x = state_term[s0:s1].unsqueeze(1) + vertex_term[v0:v1]
            for layer in layers[1:]:
                x = layer(x)
            return x.squeeze(-1)

        return q

    def _low_rank_evaluator(self, layers, state_term, vertex_term, w_action, vertices):
        """Second layer of a ReLU critic for all vertices: rank-N term plus exact flip correction.

        With ``z`` the first-layer state term and ``u_k = α·W_a·v_k``, unit ``j`` is
        active for every vertex if ``z_j + min_k u_kj > 0`` and inactive for every
        vertex if ``z_j + max_k u_kj <= 0``. With ``m`` the always-active mask,
        ``W2·relu(z + u_k) = W2·(m⊙z) + α·[W2·(m⊙W_a)]·v_k + Σ_{j uncertain} W2[:, j]·relu(z_j + u_kj)``.
        """
        second, rest = layers[2], layers[3:]
        w2 = second.weight
        u_min, u_max = vertex_term.min(0).values, vertex_term.max(0).values
        cache: dict[str, object] = {}

        def prepare(s0: int, s1: int) -> None:
            z = state_term[s0:s1]
            active = z + u_min > 0
            uncertain = ~active & (z + u_max > 0)
            m = active.to(z.dtype)
            base = (m * z) @ w2.T
            if second.bias is not None:
                base = base + second.bias
            # right-hand factors of one batched product: the rank-N slope W2·(m ⊙ W_a), shape
            # (b, N, H2), stacked with the W2 columns of the units that may flip, (b, F, H2)
            factors = [torch.matmul(w2, m.unsqueeze(-1) * w_action).transpose(1, 2)]
            n_flip = int(uncertain.sum(-1).max()) if uncertain.any() else 0
            flips = None
            if n_flip:
                order = torch.argsort(uncertain.to(torch.int8), dim=-1, descending=True, stable=True)
                idx = order[:, :n_flip]
                valid = uncertain.gather(1, idx).to(z.dtype)
                flips = (idx, valid, z.gather(1, idx))
                factors.append(w2.T[idx])
            cache.update(key=(s0, s1), base=base.unsqueeze(1), factors=torch.cat(factors, 1), flips=flips)

        def q(s0: int, s1: int, v0: int, v1: int) -> torch.Tensor:
            if cache.get("key") != (s0, s1):
                prepare(s0, s1)
            factors = cache["factors"]
            steps = (self._alpha * vertices[v0:v1]).expand(factors.shape[0], -1, -1)  # (b, k, N)
            if cache["flips"] is not None:
                idx, valid, z_f = cache["flips"]
                u_f = vertex_term[v0:v1][:, idx].permute(1, 0, 2)  # (b, k, F)
                steps = torch.cat([steps, torch.relu(z_f.unsqueeze(1) + u_f) * valid.unsqueeze(1)], -1)
            x = torch.baddbmm(cache["base"], steps, factors)  # one pass writes (b, k, H2)
            for layer in rest:
                x = layer(x)
            return x.squeeze(-1)

        return q

    @torch.no_grad()
    def _screened(self, obs: TensorDictBase, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """bf16 pass over every vertex, float32 re-check of the ``screen_top_k`` best (approximate)."""
        vertices = self.vertices().to(action)
        k = min(self.screen_top_k, vertices.shape[0])
        with torch.autocast(device_type=action.device.type, dtype=torch.bfloat16):
            coarse = self._all_values(obs, action, vertices).float()
        # candidates in vertex order, so the float32 argmin breaks ties to the lowest index
        candidates = coarse.topk(k, dim=-1, largest=False).indices.sort(-1).values
        chosen = vertices[candidates]  # (n, k, N)
        q = self._critic_value(
            obs.unsqueeze(-1).expand(*candidates.shape),
            mix_actions(action.unsqueeze(-2), chosen, self._alpha),
        )
        best = q.argmin(-1, keepdim=True)
        return chosen.gather(1, best.unsqueeze(-1).expand(-1, 1, chosen.shape[-1])).squeeze(1), q.gather(
            1, best
        ).squeeze(1)

    def _all_values(self, obs: TensorDictBase, action: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
        """``Q(s, mix(a, v))`` for every state and vertex, ``(n, 2^N)``, in chunks under ``max_memory_mb``."""
        lead = action.shape[:-2]  # (S,) for a seed-stacked critic: every chunk spans all seeds
        n_states, n_vertices = action.shape[-2], vertices.shape[0]
        factored = self._factored_evaluator(obs, action, vertices) if self.factored else None
        pairs = max(1, int(self.max_memory_mb * 2**20) // (self._bytes_per_pair * lead.numel()))
        state_chunk = min(n_states, pairs)
        vertex_chunk = max(1, min(n_vertices, pairs // state_chunk))
        out = torch.empty(*lead, n_states, n_vertices, device=action.device, dtype=action.dtype)
        for s0 in range(0, n_states, state_chunk):
            s1 = min(s0 + state_chunk, n_states)
            for v0 in range(0, n_vertices, vertex_chunk):
                v1 = min(v0 + vertex_chunk, n_vertices)
                if factored is not None:
                    out[s0:s1, v0:v1] = factored(s0, s1, v0, v1)
                else:
                    chunk = action[..., s0:s1, :]
                    mixed = mix_actions(chunk.unsqueeze(-2), vertices[v0:v1], self._alpha)
                    states = obs[..., s0:s1]
                    out[..., s0:s1, v0:v1] = self._critic_value(
                        states.unsqueeze(-1).expand(*states.batch_size, v1 - v0), mixed
                    )
        return out

    @torch.no_grad()
    def _exhaustive(self, obs: TensorDictBase, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.screen is not None:
            return self._screened(obs, action)
        vertices = self.vertices().to(action)
        # (n, 2^N) values are small next to the chunked activations; argmin keeps the first
        # (lowest-index) vertex on ties, however the evaluation was chunked
        values = self._all_values(obs, action, vertices)
        best_value, best_index = values.min(-1)
        return vertices[best_index], best_value

    def _sign(self, obs: TensorDictBase, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # Detached copies of whatever parameters are loaded now (live or target):
        # the backward pass reaches the action only, never the critic's weights.
        if any(isinstance(p, nn.parameter.UninitializedParameter) for p in self.critic.parameters()):
            raise ValueError(
                "search='sign' on a critic with uninitialised (lazy) layers: run the critic once on a "
                "batch (critic(td)) before the search, so that its input sizes are known."
            )
        params = TensorDict.from_module(self.critic).detach()
        with params.to_module(self.critic, preserve_module_state=False), torch.enable_grad():
            probe = action.clone().requires_grad_(True)
            q = self._critic_value(obs, probe)
            grad = torch.autograd.grad(q.sum(), probe, allow_unused=True)[0] if q.requires_grad else None
        if grad is None:
            raise ValueError(
                f"search='sign': the critic's output does not depend on {self.action_key!r} (no gradient "
                "reaches it), so there is no worst vertex to find; check the critic's in_keys and that "
                "its forward uses the action."
            )
        low, high = self.low.to(action), self.high.to(action)
        adversary = torch.where(grad > 0, low, high)
        with torch.no_grad():
            value = self._critic_value(obs, mix_actions(action, adversary, self._alpha))
        return adversary, value

    def extra_repr(self) -> str:
        """Shows α, the strategy and the keys in ``repr``."""
        return (
            f"alpha={self._alpha}, search={self._search!r} (runs {self.resolved_search!r}), "
            f"N={self.action_dim}, in_keys={self.in_keys}, out_keys={self.out_keys}"
        )
