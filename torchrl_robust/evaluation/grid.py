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
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_robust.algorithms import make_algorithm
from torchrl_robust.config import PERTURBATION_KINDS, parse_perturbation, to_config
from torchrl_robust.envs.mujoco_params import set_mujoco_scales
from torchrl_robust.evaluation.stats import mean_ci
from torchrl_robust.trainers.checkpoint import CheckpointManager, run_complete
from torchrl_robust.trainers.factories import mix_transform
from torchrl_robust.trainers.runs import load_run

__all__ = ["PERTURBATION_KINDS", "Cell", "evaluate_grid", "first_episodes", "load_run", "parse_perturbation"]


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


def _policy(agent, cell: Cell) -> tuple[TensorDictModuleBase, float]:
    if cell.kind == "none":
        return agent.actor, 0.0
    if cell.kind == "random_action":
        return TensorDictSequential(agent.actor, _RandomAction(agent.spec, cell.level)), 0.0
    if cell.kind == "nr_random":
        return TensorDictSequential(agent.actor, _RandomAdversary(agent.spec)), cell.level
    agent.attack.alpha = cell.level  # the run's one attack module (its own α, not the training one)
    return TensorDictSequential(agent.actor, agent.attack), cell.level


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
    done = rollout["next", "done"].reshape(rollout.shape).long()
    # a step counts while no done came before it (its own done included)
    counted = (done.cumsum(-1) - done) == 0
    reward = rollout["next", "reward"].reshape(rollout.shape)
    returns = torch.where(counted, reward, torch.zeros_like(reward)).sum(-1)
    return returns.tolist(), counted.sum(-1).tolist()


def _run_cells(run_dir: str, cells: list[Cell], episodes: int, seed: int, scale_inertia: bool) -> list[dict]:
    torch.set_num_threads(1)
    _, env, agent = load_run(run_dir, num_envs=episodes)
    transform = mix_transform(env)
    done_shape = env.full_done_spec["done"].shape
    rows = []
    for cell in cells:
        set_mujoco_scales(
            env, mass_scale=cell.mass, friction_scale=cell.friction, scale_inertia=scale_inertia
        )
        policy, alpha = _policy(agent, cell)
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
        rows.append({**cell.__dict__, "returns": returns, "lengths": lengths})
    env.close()
    return rows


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
) -> dict[str, Any]:
    """Evaluates the run in ``run_dir`` on every cell of masses × frictions × perturbations.

    Returns:
        ``{"run": {...}, "rows": [...], "wall_time_s": ..., "cells": n}``; each row holds
        the cell, the per-episode returns and lengths, and mean/std/95% CI.
    """
    from omegaconf import OmegaConf

    for name, values in (("mass", masses), ("friction", frictions)):
        for v in values:
            if not v > 0:
                raise ValueError(f"{name} factor {v} must be positive (1.0 = nominal).")
    kinds = [parse_perturbation(p) for p in perturbations]
    cells = [Cell(float(m), float(f), k, lv) for m, f, (k, lv) in itertools.product(masses, frictions, kinds)]
    run_dir = Path(run_dir)
    cfg = to_config(OmegaConf.load(run_dir / "config.yaml"))
    workers = max(1, min(workers, len(cells)))
    started = time.perf_counter()
    chunks = [cells[i::workers] for i in range(workers)]
    args = [(str(run_dir), chunk, episodes, seed, scale_inertia) for chunk in chunks]
    if workers == 1:
        parts = [_run_cells(*args[0])]
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            parts = pool.starmap(_run_cells, args)
    rows = sorted(
        (row for part in parts for row in part),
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
    state = CheckpointManager(run_dir / "checkpoints").load()[0]["run_state"]
    run_info = {
        "run_dir": str(run_dir),
        "algo": cfg.algo.name,
        "alpha": float(cfg.alpha),
        "seed": int(cfg.seed),
        "env": cfg.env.name,
        **make_algorithm(cfg.algo).run_info(),
        "frames": int(state["frames"]),  # of the checkpoint evaluated
        "complete": run_complete(run_dir),  # False: an interrupted run's last checkpoint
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
