"""The trainer: factories, checkpoints, metrics, the loop, and rebuilding a run from its folder."""

from torchrl_robust.algorithms import UpdateSchedule
from torchrl_robust.trainers.checkpoint import CheckpointManager
from torchrl_robust.trainers.evaluation import attack_drop, critic_calibration, evaluate, run_episodes
from torchrl_robust.trainers.factories import (
    Agent,
    make_actor,
    make_agent,
    make_collector,
    make_critic,
    make_env,
    make_exploration_policy,
    make_losses,
    make_optimisers,
    make_replay_buffer,
    mix_transform,
    observation_norm,
)
from torchrl_robust.trainers.metrics import MetricsLogger
from torchrl_robust.trainers.runs import load_run
from torchrl_robust.trainers.seed_stack import SeedStackTrainer, train_seeds
from torchrl_robust.trainers.trainer import RunState, train, training_alpha

__all__ = [
    "Agent",
    "CheckpointManager",
    "MetricsLogger",
    "RunState",
    "SeedStackTrainer",
    "UpdateSchedule",
    "attack_drop",
    "critic_calibration",
    "evaluate",
    "load_run",
    "make_actor",
    "make_agent",
    "make_collector",
    "make_critic",
    "make_env",
    "make_exploration_policy",
    "make_losses",
    "make_optimisers",
    "make_replay_buffer",
    "mix_transform",
    "observation_norm",
    "run_episodes",
    "train",
    "train_seeds",
    "training_alpha",
]
