"""Evaluate a trained run over a grid of MuJoCo parameters and action perturbations.

A grid cell is ``(mass, friction, perturbation kind, level)``. Each cell runs the
deterministic protagonist for a fixed number of episodes whose seeds
(``seed + episode``) are the same for every run and cell, so comparisons across
algorithms are paired. The episodes of a cell run side by side in one batched env
(a gymnasium ``SyncVectorEnv`` of ``episodes`` copies: one policy call and one
TorchRL step per ``episodes`` env steps; 1.7x faster than one env per episode on
an 11-mass Hopper grid, where the copies whose episode ended keep stepping until
the longest one ends). Copy ``e`` is seeded ``seed + e`` and starts the episode a
single env seeded ``seed + e`` would; the trajectories agree up to float rounding
of the batched policy call, which a long episode can amplify. The cells are split
over worker processes; each worker builds its env once and changes the MuJoCo
parameters between cells (nominal × factor from cached values), so an 11 × 11 grid
costs ``workers`` env set-ups, not 121.

Perturbation kinds:

- ``none``: the protagonist alone.
- ``random_action:p``: with probability ``p`` per step the executed action is
  uniform in the box (Tessler et al.'s test).
- ``nr_random:α``: the NR mix with a uniformly random adversary at ``α``.
- ``vertex:α``: the worst-case vertex adversary at ``α`` on the run's own critic
  (a test-time attack none of the references offers).
- ``judge_vertex:α``: the same attack searched with a fixed *judge* critic (``judge=``, a
  finished run of the same env trained independently of the runs evaluated), so that a
  policy whose own critic is wrong about it cannot look unattackable because of that critic.

Beside the returns, every run gets the two numbers a robustness number rests on, from the
nominal cell (mass 1, friction 1, ``none``) and the same episode seeds: the critic's
calibration (:func:`~torchrl_robust.trainers.evaluation.critic_calibration` of
``Q(s, π(s))`` on the episodes' states, in the update's reward units) and the attack's
realised strength (:func:`~torchrl_robust.trainers.evaluation.attack_drop`: nominal minus
``vertex`` at the run's training α, paired by seed). With a judge, the same two numbers for the
judge's critic: its calibration on this policy's nominal episodes (the judge is a critic of
another policy, so this says how far its values are from this one's returns) and the drop of
``judge_vertex`` at the training α. A grid without those cells runs them anyway, without adding
them to its rows.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import multiprocessing as mp
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_robust.algorithms import make_algorithm
from torchrl_robust.config import (
    PERTURBATION_KINDS,
    RESUMABLE_KEYS,
    Config,
    config_to_dict,
    parse_perturbation,
    to_config,
)
from torchrl_robust.envs.mujoco_params import set_mujoco_scales
from torchrl_robust.evaluation.stats import mean_ci
from torchrl_robust.evaluation.sweep import EvaluationWarning, evaluated_checkpoint
from torchrl_robust.trainers.checkpoint import CheckpointError, run_complete
from torchrl_robust.trainers.evaluation import Episode, attack_drop, critic_calibration
from torchrl_robust.trainers.factories import mix_transform
from torchrl_robust.trainers.runs import load_run

__all__ = [
    "PERTURBATION_KINDS",
    "Cell",
    "config_id",
    "evaluate_grid",
    "evaluated_checkpoint",
    "first_episodes",
    "load_run",
    "parse_perturbation",
    "split_episodes",
]

# training keys that do not change what is trained: a run and its longer (or shorter) copy are
# the same experiment (``config_id``)
_BOOKKEEPING_KEYS = ("total_frames", "eval_every", "eval_episodes", "eval_adversary", "checkpoint_every",
                     "log_every")  # fmt: skip


@dataclass(frozen=True)
class Cell:
    """One grid cell."""

    mass: float
    friction: float
    kind: str
    level: float


class _RandomAction(TensorDictModuleBase):
    """With probability ``p`` per step, replaces the action by a uniform draw in the box."""

    def __init__(self, spec, p: float, key: str = "action") -> None:
        super().__init__()
        self.spec, self.p, self.key = spec, p, key
        self.in_keys, self.out_keys = [key], [key]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        action = td.get(self.key)
        swap = torch.rand((*action.shape[:-1], 1)) < self.p
        td.set(self.key, torch.where(swap, self.spec.rand(action.shape[:-1]).to(action), action))
        return td


class _RandomAdversary(TensorDictModuleBase):
    """A uniformly random adversary action."""

    def __init__(self, spec, key: str = "adversary_action") -> None:
        super().__init__()
        self.spec, self.key = spec, key
        self.in_keys, self.out_keys = ["action"], [key]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set(self.key, self.spec.rand(td.get("action").shape[:-1]))
        return td


@contextlib.contextmanager
def _stdlib_start_method():
    """Make the process-wide start method one a freshly spawned child can resolve, for the block.

    A spawned child sets its start method to its parent's *process-wide* one before it imports
    anything, whatever context started it. Inside a loky worker (Hydra's joblib launcher,
    ``hydra/launcher=local``) that method is ``"loky"``, which the child cannot resolve: every pool
    worker then dies at start and the pool respawns it forever, a silent hang. The grid's own pool is
    a stdlib ``spawn`` pool, so its children are told ``"spawn"`` while it runs.
    """
    current = mp.get_start_method(allow_none=True)
    if current is None or current in ("fork", "spawn", "forkserver"):
        yield
        return
    mp.set_start_method("spawn", force=True)
    try:
        yield
    finally:
        mp.set_start_method(current, force=True)


def _policy(agent, cell: Cell, judge=None) -> tuple[TensorDictModuleBase, float]:
    if cell.kind == "none":
        return agent.actor, 0.0
    if cell.kind == "random_action":
        return TensorDictSequential(agent.actor, _RandomAction(agent.spec, cell.level)), 0.0
    if cell.kind == "nr_random":
        return TensorDictSequential(agent.actor, _RandomAdversary(agent.spec)), cell.level
    if cell.kind == "judge_vertex":  # the judge's critic searches the vertices of this run's action box
        judge.attack.alpha = cell.level
        return TensorDictSequential(agent.actor, judge.attack), cell.level
    agent.attack.alpha = cell.level  # the run's one attack module (its own α, not the training one)
    return TensorDictSequential(agent.actor, agent.attack), cell.level


def config_id(cfg: Config) -> str:
    """A short hash of what a run trains: its config without how it ran or how long.

    Left out: the keys a resume may change (``RESUMABLE_KEYS``: device, threads, logger,
    ...) and the training budget and bookkeeping (``train.total_frames``,
    ``train.eval_every``, ...), so that an interrupted run's early checkpoint and the
    finished run have the same id and are never pooled as two seeds.

    Examples:
        >>> cfg = lambda **kw: to_config({"algo": {"name": "ddpg"}, **kw})
        >>> a = config_id(cfg(seed=1, train={"total_frames": 1000}, threads=4))
        >>> a == config_id(cfg(seed=1, train={"total_frames": 9})), a == config_id(cfg(seed=2))
        (True, False)
    """
    d = {k: v for k, v in config_to_dict(cfg).items() if k not in RESUMABLE_KEYS}
    d["train"] = {k: v for k, v in d["train"].items() if k not in _BOOKKEEPING_KEYS}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def _first_episode_mask(rollout: TensorDictBase) -> torch.Tensor:
    """``[batch, time]``: the steps of each batch entry's first episode."""
    done = rollout["next", "done"].reshape(rollout.shape).long()
    # a step counts while no done came before it (its own done included)
    return (done.cumsum(-1) - done) == 0


def first_episodes(rollout: TensorDictBase) -> tuple[list[float], list[int]]:
    """Return and length of each batch entry's first episode in a ``[batch, time]`` rollout.

    Steps after an entry's first ``done`` (an auto-reset episode, or the rows a
    ``break_when_all_done`` rollout repeats) are not counted.

    Examples:
        >>> from tensordict import TensorDict
        >>> done = torch.tensor([[0, 1, 0], [0, 0, 1]], dtype=torch.bool).unsqueeze(-1)
        >>> td = TensorDict({("next", "done"): done, ("next", "reward"): torch.ones(2, 3, 1)}, [2, 3])
        >>> first_episodes(td)
        ([2.0, 3.0], [2, 3])
    """
    counted = _first_episode_mask(rollout)
    reward = rollout["next", "reward"].reshape(rollout.shape)
    returns = torch.where(counted, reward, torch.zeros_like(reward)).sum(-1)
    return returns.tolist(), counted.sum(-1).tolist()


def split_episodes(rollout: TensorDictBase, q: torch.Tensor | None = None) -> list[Episode]:
    """Each batch entry's first episode of a ``[batch, time]`` rollout as an :class:`Episode`.

    ``q`` (``[batch, time]``, the critic's value of every step's state and action) is cut
    the same way, for :func:`~torchrl_robust.trainers.evaluation.critic_calibration`.

    Examples:
        >>> from tensordict import TensorDict
        >>> done = torch.tensor([[0, 1, 0], [0, 0, 1]], dtype=torch.bool).unsqueeze(-1)
        >>> td = TensorDict({("next", "done"): done, ("next", "terminated"): done,
        ...                  ("next", "reward"): torch.ones(2, 3, 1)}, [2, 3])
        >>> [(e.ret, e.length, e.terminated, e.q.tolist()) for e in split_episodes(td, torch.ones(2, 3))]
        [(2.0, 2, True, [1.0, 1.0]), (3.0, 3, True, [1.0, 1.0, 1.0])]
    """
    counted = _first_episode_mask(rollout)
    reward = rollout["next", "reward"].reshape(rollout.shape).double()
    terminated = rollout["next", "terminated"].reshape(rollout.shape)
    out = []
    for b in range(rollout.shape[0]):
        keep = counted[b]
        rewards = reward[b][keep].numpy()
        qs = None if q is None else q[b][keep].double().numpy()
        out.append(Episode(float(rewards.sum()), len(rewards), bool(terminated[b][keep][-1]), rewards, qs))
    return out


def _q_values(critic, rollout: TensorDictBase) -> torch.Tensor:
    """``critic``'s value of every step of ``rollout`` (its observations and executed actions)."""
    with torch.no_grad():
        td = rollout.select(*critic.in_keys).clone()
        return critic(td)[critic.out_keys[0]].reshape(rollout.shape)


def _run_cells(
    run_dir: str,
    cells: list[Cell],
    episodes: int,
    seed: int,
    scale_inertia: bool,
    keep: tuple[Cell, ...],
    judge_dir: str | None = None,
) -> dict[str, Any]:
    """The cells' rows; the cells in ``keep`` also keep their episodes (with Q on the nominal cell)."""
    torch.set_num_threads(1)
    _, env, agent = load_run(run_dir, num_envs=episodes)
    judge = None if judge_dir is None else load_run(judge_dir, perturbable=False)[2]
    transform = mix_transform(env)
    done_shape = env.full_done_spec["done"].shape
    rows = []
    for cell in cells:
        set_mujoco_scales(
            env, mass_scale=cell.mass, friction_scale=cell.friction, scale_inertia=scale_inertia
        )
        policy, alpha = _policy(agent, cell, judge)
        transform.alpha = alpha
        env.set_seed(seed)  # copy e starts the episode a single env seeded seed + e would
        torch.manual_seed(seed)  # the random perturbations are paired across runs too
        # After a rollout, a plain reset() would let TorchRL's VecGymEnvTransform hand back the
        # copies that auto-reset mid-rollout (unseeded) as they are: ask for a full reset. (Before
        # any step, the transform has no done memo and an explicit "_reset" fails in TorchRL 0.15.)
        # (A new request each time: reset() and rollout() write into the tensordict they are given.)
        full_reset = TensorDict({"_reset": torch.ones(done_shape, dtype=torch.bool)}, env.batch_size)
        start = env.reset(full_reset if rows else None)
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = env.rollout(
                100_000, policy, tensordict=start, auto_reset=False,
                break_when_any_done=False, break_when_all_done=True,
            )  # fmt: skip
        returns, lengths = first_episodes(rollout)
        row = {**cell.__dict__, "returns": returns, "lengths": lengths}
        if cell in keep:
            nominal = cell.kind == "none"  # the protagonist alone: the rollout's "action" is π(s)
            row["_episodes"] = split_episodes(rollout, _q_values(agent.critic, rollout) if nominal else None)
            if nominal and judge is not None:
                row["_judge_episodes"] = split_episodes(rollout, _q_values(judge.critic, rollout))
        rows.append(row)
    env.close()
    return {"rows": rows, "attack_search": agent.attack.resolved_search}


def _judge_checks(
    judge_cfg: Config | None,
    nominal: list[Episode],
    judged: list[Episode] | None,
    attacked: list[Episode] | None,
) -> dict[str, Any]:
    """The judge critic's calibration on this run's nominal episodes and the judged attack's drop."""
    if judge_cfg is None:  # the same keys without a judge: every run's info has one schema
        return {
            "judge_q_bias": None,
            "judge_q_bias_ratio": None,
            "judge_attack_drop": None,
            "judge_attack_drop_ci": None,
        }
    calibration = critic_calibration(
        judged, gamma=judge_cfg.optim.gamma, reward_scale=judge_cfg.env.reward_scale
    )
    drop = None if attacked is None else attack_drop(nominal, attacked)
    return {
        "judge_q_bias": calibration["q_bias"],
        "judge_q_bias_ratio": calibration["q_bias_ratio"],
        "judge_attack_drop": None if drop is None else drop["attack_drop"],
        "judge_attack_drop_ci": None
        if drop is None
        else [drop["attack_drop_ci_low"], drop["attack_drop_ci_high"]],
    }


def _load_judge(judge: str | Path, cfg: Config) -> Config:
    """The judge run's config, after checking its critic can judge a run trained with ``cfg``."""
    from omegaconf import OmegaConf

    judge = Path(judge)
    if not (judge / "config.yaml").exists():
        raise FileNotFoundError(f"grid.judge={str(judge)!r} is not a run folder (no config.yaml).")
    if not run_complete(judge):
        raise ValueError(
            f"grid.judge={str(judge)!r} is not a finished run: a judge must be a fixed, finished critic."
        )
    try:  # a finished judge whose final checkpoint is damaged would judge with an earlier critic
        evaluated_checkpoint(judge)
    except CheckpointError as err:
        raise ValueError(f"grid.judge={str(judge)!r} cannot judge: {err}") from err
    judge_cfg = to_config(OmegaConf.load(judge / "config.yaml"))
    if judge_cfg.env.name != cfg.env.name:
        raise ValueError(
            f"grid.judge={str(judge)!r} was trained on {judge_cfg.env.name}, the run on {cfg.env.name}: "
            "pick a judge trained on the same env."
        )
    if judge_cfg.env.obs_norm or cfg.env.obs_norm:
        raise ValueError(
            f"grid.judge={str(judge)!r}: the judge or the run normalises observations (env.obs_norm), so the "
            "judge's critic would read observations on another scale; use runs without obs_norm."
        )
    return judge_cfg


def _checks(cfg: Config, nominal: list[Episode], attacked: list[Episode] | None) -> dict[str, Any]:
    """The run's calibration on the nominal episodes and the attack's drop (``None`` at α = 0)."""
    calibration = critic_calibration(nominal, gamma=cfg.optim.gamma, reward_scale=cfg.env.reward_scale)
    drop = None if attacked is None else attack_drop(nominal, attacked)
    return {
        "q_bias": calibration["q_bias"],
        "q_bias_ratio": calibration["q_bias_ratio"],
        "q_mean": calibration["q_mean"],
        "mc_return": calibration["mc_return"],
        "calibration_states": calibration["states"],
        # at α = 0 the mix ignores the adversary: there is no attack to measure (as in training)
        "attack_alpha": float(cfg.alpha),
        "attack_drop": None if drop is None else drop["attack_drop"],
        "attack_drop_ci": None if drop is None else [drop["attack_drop_ci_low"], drop["attack_drop_ci_high"]],
    }


def evaluate_grid(
    run_dir: str | Path,
    *,
    masses: Sequence[float] = (1.0,),
    frictions: Sequence[float] = (1.0,),
    perturbations: Sequence[str] = ("none",),
    episodes: int = 10,
    seed: int = 12_345,
    workers: int = 2,
    scale_inertia: bool = False,
    judge: str | Path | None = None,
) -> dict[str, Any]:
    """Evaluates the run in ``run_dir`` on every cell of masses × frictions × perturbations.

    ``judge`` (a finished run folder of the same env, without obs_norm) is the critic the
    ``judge_vertex:α`` cells search; with it, ``run`` also holds ``judge`` (its folder),
    ``judge_q_bias`` / ``judge_q_bias_ratio`` (its values on this run's nominal episodes)
    and ``judge_attack_drop`` (and ``_ci``) at ``cfg.alpha``.

    An unfinished run (its last checkpoint, no complete ``result.json``) is evaluated
    with an :class:`~torchrl_robust.evaluation.sweep.EvaluationWarning` naming it; its
    ``run`` info says ``complete: False``.

    Returns:
        ``{"run": {...}, "rows": [...], "wall_time_s": ..., "cells": n}``; each row holds
        the cell, the per-episode returns and lengths, and mean/std/95% CI. ``run`` holds
        the run's identity (``algo``, ``alpha``, ``seed``, ``env``, the algorithm's
        ``run_info``, ``config_id``), the checkpoint's ``frames``, ``complete``, and the
        checks on the nominal cell's episodes: ``q_bias``, ``q_bias_ratio``, ``q_mean``,
        ``mc_return`` (``critic_calibration``, reward × ``cfg.env.reward_scale``,
        discount ``cfg.optim.gamma``), ``attack_drop`` (and ``attack_drop_ci``) at
        ``attack_alpha`` = ``cfg.alpha``, ``attack_search`` (the attack's resolved search).

    Raises:
        FileNotFoundError: ``run_dir`` (or ``judge``) has no ``config.yaml`` or no checkpoint.
        CheckpointError: its checkpoints are all damaged, or the run finished but its newest valid
            checkpoint is not the final one (:func:`evaluated_checkpoint`).
        ValueError: ``judge_vertex`` cells without a ``judge``, or a judge that is unfinished
            (or finished with a damaged final checkpoint), of another env, or with obs_norm on
            either side.
    """
    from omegaconf import OmegaConf

    for name, values in (("mass", masses), ("friction", frictions)):
        for v in values:
            if not v > 0:
                raise ValueError(f"{name} factor {v} must be positive (1.0 = nominal).")
    kinds = [parse_perturbation(p) for p in perturbations]
    cells = [Cell(float(m), float(f), k, lv) for m, f, (k, lv) in itertools.product(masses, frictions, kinds)]
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").exists():
        raise FileNotFoundError(f"{run_dir} is not a run directory (no config.yaml).")
    cfg = to_config(OmegaConf.load(run_dir / "config.yaml"))
    if any(c.kind == "judge_vertex" for c in cells) and judge is None:
        raise ValueError("judge_vertex cells need a judge critic: pass judge=<a finished run folder>.")
    judge_cfg = None if judge is None else _load_judge(judge, cfg)
    # in this process, before any worker starts: a run without a valid checkpoint fails here, and so
    # does a finished run whose final checkpoint is damaged
    frames, complete = evaluated_checkpoint(run_dir)
    if not complete:
        warnings.warn(
            f"{run_dir} is unfinished (a checkpoint at {frames:,} of {cfg.train.total_frames:,} frames, no "
            "complete result.json): its numbers are not a finished run's, and the summaries leave it out "
            "unless grid.allow_incomplete=true.",
            EvaluationWarning,
            stacklevel=2,
        )
    # the checks' cells: evaluated anyway where the grid lacks them, kept out of its rows
    nominal = Cell(1.0, 1.0, "none", 0.0)
    attack = Cell(1.0, 1.0, "vertex", float(cfg.alpha)) if cfg.alpha > 0 else None
    judged = Cell(1.0, 1.0, "judge_vertex", float(cfg.alpha)) if cfg.alpha > 0 and judge is not None else None
    keep = tuple(c for c in (nominal, attack, judged) if c is not None)
    extra = [c for c in keep if c not in cells]
    todo = cells + extra
    workers = max(1, min(workers, len(todo)))
    started = time.perf_counter()
    chunks = [todo[i::workers] for i in range(workers)]
    judge_dir = None if judge is None else str(judge)
    args = [(str(run_dir), chunk, episodes, seed, scale_inertia, keep, judge_dir) for chunk in chunks]
    if workers == 1:
        parts = [_run_cells(*args[0])]
    else:
        with _stdlib_start_method(), mp.get_context("spawn").Pool(workers) as pool:
            parts = pool.starmap(_run_cells, args)
    done = [row for part in parts for row in part["rows"]]
    kept = {
        Cell(r["mass"], r["friction"], r["kind"], r["level"]): r.pop("_episodes")
        for r in done
        if "_episodes" in r
    }
    judge_nominal = next((r.pop("_judge_episodes") for r in done if "_judge_episodes" in r), None)
    checks = _checks(cfg, kept[nominal], kept.get(attack))
    checks.update(_judge_checks(judge_cfg, kept[nominal], judge_nominal, kept.get(judged)))
    rows = sorted(
        (row for row in done if Cell(row["mass"], row["friction"], row["kind"], row["level"]) not in extra),
        key=lambda r: (r["kind"], r["level"], r["mass"], r["friction"]),
    )
    for row in rows:
        stats = mean_ci(row["returns"])
        row.update(
            return_mean=stats["mean"],
            return_std=stats["std"],
            ci_low=stats["ci_low"],
            ci_high=stats["ci_high"],
            episodes=stats["n"],
        )
    run_info = {
        "run_dir": str(run_dir),
        "algo": cfg.algo.name,
        "alpha": float(cfg.alpha),
        "seed": int(cfg.seed),
        "env": cfg.env.name,
        **make_algorithm(cfg.algo).run_info(),
        "config_id": config_id(cfg),
        "frames": frames,  # of the checkpoint evaluated
        "complete": complete,  # False: an interrupted run's last checkpoint
        **checks,
        "attack_search": parts[0]["attack_search"],
        "judge": judge_dir,
    }
    return {
        "run": run_info,
        "rows": rows,
        "cells": len(cells),
        "episodes_per_cell": episodes,
        "episode_seeds": [seed + e for e in range(episodes)],
        "workers": workers,
        "wall_time_s": time.perf_counter() - started,
    }
