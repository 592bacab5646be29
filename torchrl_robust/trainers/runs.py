"""Rebuild a training run (env and networks) from its folder: for evaluation, notebooks and analysis."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import OmegaConf

from torchrl_robust.config import to_config
from torchrl_robust.trainers.checkpoint import CheckpointManager, run_complete
from torchrl_robust.trainers.factories import make_agent, make_env, observation_norm

__all__ = ["load_run"]


def load_run(run_dir: str | Path, *, perturbable: bool = True, num_envs: int = 0):
    """Rebuilds a finished run's env (with a ``MujocoPerturbation``) and networks from its last checkpoint.

    Args:
        run_dir: the run directory (``config.yaml`` and ``checkpoints/``).
        perturbable: give the env a ``MujocoPerturbation`` (at nominal factors).
        num_envs: ``k > 0`` builds a batched env of ``k`` copies (see
            :func:`~torchrl_robust.trainers.factories.make_env`).

    Returns:
        ``(cfg, env, agent)``; ``agent.frames`` is the checkpoint's frame count and
        ``agent.complete`` whether the run finished (``result.json`` with status complete).
    """
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").exists():
        raise FileNotFoundError(f"{run_dir} is not a run directory (no config.yaml).")
    cfg = to_config(OmegaConf.load(run_dir / "config.yaml"))
    loaded = CheckpointManager(run_dir / "checkpoints").load()
    if loaded is None:
        raise FileNotFoundError(f"{run_dir} has no checkpoint to evaluate.")
    state = loaded[0]
    env = make_env(cfg.env, 0.0, perturbable=perturbable, num_envs=num_envs)
    norm = observation_norm(env)
    if norm is not None:
        norm.load_state_dict(state["obs_norm"])
    agent = make_agent(cfg, env, torch.device("cpu"))
    agent.actor.load_state_dict(state["actor"])
    agent.critic.load_state_dict(state["critic"])
    agent.frames = int(state["run_state"]["frames"])
    agent.complete = run_complete(run_dir)
    return cfg, env, agent
