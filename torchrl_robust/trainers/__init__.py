"""The trainer: factories, checkpoints, metrics, the loop, and rebuilding a run from its folder."""

from typing import TYPE_CHECKING

from torchrl_robust._lazy import lazy_exports

# imported on first use (torchrl_robust._lazy): the torch-free modules here (the run lock, the checkpoint
# files, the messages) then cost no torch import, so an evaluation rerun that finds its work done starts fast
_FACTORIES = (
    "Agent make_actor make_agent make_collector make_critic make_env make_exploration_policy make_losses "
    "make_optimisers make_replay_buffer mix_transform observation_norm"
).split()
_EXPORTS = {
    "UpdateSchedule": "torchrl_robust.algorithms",
    "CheckpointManager": f"{__name__}.checkpoint",
    **dict.fromkeys(
        ["attack_drop", "critic_calibration", "evaluate", "run_episodes"], f"{__name__}.evaluation"
    ),
    **dict.fromkeys(_FACTORIES, f"{__name__}.factories"),
    "MetricsLogger": f"{__name__}.metrics",
    "load_run": f"{__name__}.runs",
    **dict.fromkeys(["SeedStackTrainer", "train_seeds"], f"{__name__}.seed_stack"),
    **dict.fromkeys(["RunState", "train", "training_alpha"], f"{__name__}.trainer"),
}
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
__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)

if TYPE_CHECKING:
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
