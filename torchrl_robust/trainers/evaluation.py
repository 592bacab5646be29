"""Deterministic evaluation episodes of the protagonist, alone or against an adversary, and what they say.

Besides the returns, an evaluation measures the two things every robustness number rests on:

- **calibration** of the critic (:func:`critic_calibration`): its ``Q(s, π(s))`` on the
  nominal episodes' states against the discounted return those states actually earned,
  in the update's reward units (reward × ``reward_scale``, discount γ);
- **the attack's realised strength** (:func:`attack_drop`): the nominal return minus the
  return under the worst-vertex attack, episode by episode with the same env seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_robust.trainers.factories import mix_transform

__all__ = ["Episode", "attack_drop", "critic_calibration", "discounted_returns", "evaluate", "run_episodes"]


@dataclass
class Episode:
    """One evaluation episode: its return, length, and how it ended.

    Attributes:
        ret: the undiscounted return (env reward units).
        length: steps.
        terminated: ended by the env's termination (a fall), not its time limit.
        rewards: per-step rewards (env units), kept for calibration.
        q: the critic's ``Q(s_t, π(s_t))`` per step, when a critic was given.
    """

    ret: float
    length: int
    terminated: bool
    rewards: np.ndarray = field(repr=False)
    q: np.ndarray | None = field(default=None, repr=False)


@torch.no_grad()
def run_episodes(
    env: EnvBase,
    actor: TensorDictModuleBase,
    *,
    episodes: int,
    alpha: float = 0.0,
    adversary: TensorDictModuleBase | None = None,
    seeds: Sequence[int] | None = None,
    critic: TensorDictModuleBase | None = None,
    max_steps: int = 1_000_000,
) -> list[Episode]:
    """Runs deterministic episodes; with ``seeds``, episode ``e`` starts with ``env.set_seed(seeds[e])``.

    The env's ``ActionMixTransform`` is set to ``alpha`` for the evaluation and
    restored afterwards; with ``adversary`` the policy is ``actor`` then
    ``adversary`` (e.g. a ``VertexAdversaryModule``: the worst-case vertex attack).
    With ``critic``, ``Q(s_t, π(s_t))`` is evaluated on every visited state (one batched
    call per episode, on the protagonist's action). Episodes end with the env's own
    termination or time limit; ``max_steps`` is only a guard against envs without one.
    """
    transform = mix_transform(env)
    previous = transform.alpha
    transform.alpha = alpha if adversary is not None else 0.0
    policy = actor if adversary is None else TensorDictSequential(actor, adversary)
    out = []
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            for e in range(episodes):
                if seeds is not None:
                    env.set_seed(int(seeds[e]))
                rollout = env.rollout(max_steps, policy, break_when_any_done=True, auto_cast_to_device=True)
                out.append(_episode(rollout, critic))
    finally:
        transform.alpha = previous
    return out


def _episode(rollout: TensorDictBase, critic: TensorDictModuleBase | None) -> Episode:
    rewards = rollout["next", "reward"].reshape(-1).double().cpu().numpy()
    terminated = bool(rollout["next", "terminated"][-1].any())
    q = None
    if critic is not None:
        td = rollout.select(*critic.in_keys).clone()
        q = critic(td)[critic.out_keys[0]].reshape(-1).double().cpu().numpy()
    return Episode(float(rewards.sum()), len(rewards), terminated, rewards, q)


def evaluate(
    env: EnvBase,
    actor: TensorDictModuleBase,
    *,
    episodes: int,
    alpha: float = 0.0,
    adversary: TensorDictModuleBase | None = None,
    max_steps: int = 1_000_000,
) -> list[float]:
    """The undiscounted return of each of ``episodes`` deterministic episodes (see :func:`run_episodes`)."""
    runs = run_episodes(env, actor, episodes=episodes, alpha=alpha, adversary=adversary, max_steps=max_steps)
    return [e.ret for e in runs]


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """``G_t = Σ_k γ^k r_{t+k}`` for every step of one episode.

    Examples:
        >>> discounted_returns(np.array([1.0, 1.0, 1.0]), 0.5).tolist()
        [1.75, 1.5, 1.0]
    """
    out = np.empty_like(rewards, dtype=np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def critic_calibration(
    episodes: Sequence[Episode], *, gamma: float, reward_scale: float = 1.0, tolerance: float = 0.01
) -> dict[str, float]:
    """The critic's ``Q(s, π(s))`` against the discounted return its states really earned.

    Returns are in the update's units (reward × ``reward_scale``). A state counts when its
    return is known to within ``tolerance`` of the total discount weight: every state of
    an episode the env terminated (nothing follows a termination), and, in an episode cut
    by the time limit, the states at least ``H = ⌈log(tolerance) / log γ⌉`` steps before the
    cut (the unseen tail weighs at most ``γ^H``); later states would make any critic look
    like an overestimator.

    Returns:
        ``q_mean`` and ``mc_return`` (means over the counted states), ``q_bias``
        (``q_mean - mc_return``), ``q_bias_ratio`` (``q_mean / mc_return``; NaN when the
        return is 0) and ``states`` (how many counted).

    Examples:
        >>> ep = Episode(3.0, 3, True, np.ones(3), q=np.array([3.5, 3.0, 2.0]))
        >>> c = critic_calibration([ep], gamma=0.5)
        >>> c["mc_return"], c["q_mean"], round(c["q_bias_ratio"], 3), c["states"]
        (1.4166666666666667, 2.8333333333333335, 2.0, 3)
    """
    horizon = math.ceil(math.log(tolerance) / math.log(gamma)) if gamma < 1 else math.inf
    q_all, g_all = [], []
    for ep in episodes:
        if ep.q is None:
            raise ValueError("critic_calibration needs episodes run with critic=... (Episode.q is None).")
        g = discounted_returns(ep.rewards * reward_scale, gamma)
        keep = len(g) if ep.terminated else max(0, len(g) - horizon)
        q_all.append(ep.q[:keep])
        g_all.append(g[:keep])
    q, g = np.concatenate(q_all), np.concatenate(g_all)
    if not len(q):
        nan = float("nan")
        return {"q_mean": nan, "mc_return": nan, "q_bias": nan, "q_bias_ratio": nan, "states": 0}
    q_mean, g_mean = float(q.mean()), float(g.mean())
    return {
        "q_mean": q_mean,
        "mc_return": g_mean,
        "q_bias": q_mean - g_mean,
        "q_bias_ratio": q_mean / g_mean if g_mean != 0 else float("nan"),
        "states": len(q),
    }


def attack_drop(nominal: Sequence[Episode], attacked: Sequence[Episode]) -> dict[str, float]:
    """Nominal minus attacked return, paired episode by episode (same env seeds), with a 95% t interval.

    Examples:
        >>> mk = lambda r: Episode(r, 1, False, np.array([r]))
        >>> d = attack_drop([mk(10.0), mk(8.0)], [mk(4.0), mk(6.0)])
        >>> d["attack_drop"], d["episodes"]
        (4.0, 2)
    """
    if len(nominal) != len(attacked):
        raise ValueError(f"paired episodes needed: {len(nominal)} nominal vs {len(attacked)} attacked.")
    diff = np.array([n.ret - a.ret for n, a in zip(nominal, attacked)])
    from scipy import stats

    n = len(diff)
    half = float(stats.t.ppf(0.975, n - 1) * diff.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    mean = float(diff.mean())
    return {
        "attack_drop": mean,
        "attack_drop_ci_low": mean - half,
        "attack_drop_ci_high": mean + half,
        "episodes": n,
    }
