"""Typed configuration schema for the trainer, registered in Hydra's ConfigStore.

The YAML files under ``conf/`` fill these dataclasses; because the schema is
structured, a typo (``algo.alpah=0.1``) or a wrong type fails at compose time,
and :func:`validate_config` rejects bad values (α outside ``[0, 1]``,
``update_ratio < 1``, an unknown env) before any work starts.

Defaults follow the EAR-DDPG author's code (johnny-kim11/Accelerating-Action-
Robust-Deep-Deterministic-Policy-Gradient) unless a comment names another source;
DDPG, AR-DDPG and EAR-DDPG share everything but the ``algo`` group, so a
comparison measures the algorithm and nothing else.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from torchrl_robust.modules.vertex_adversary import SEARCH_STRATEGIES

__all__ = [
    "ALGORITHMS",
    "AlgoConfig",
    "Config",
    "EnvConfig",
    "ExplorationConfig",
    "GridConfig",
    "LoggerConfig",
    "NetworkConfig",
    "OptimConfig",
    "TrainConfig",
    "compose_config",
    "config_differences",
    "register_configs",
    "short_dirname",
    "to_config",
    "validate_config",
]

ALGORITHMS = ("ddpg", "ar_ddpg", "ear_ddpg")
SCHEDULES = ("alternate", "extra")
COMPILE_MODES = ("none", "default", "reduce-overhead")
ACTIVATIONS = ("relu", "tanh", "silu", "elu")


@dataclass
class AlgoConfig:
    """Which algorithm, and its own knobs.

    Attributes:
        name: ``ddpg`` (nominal training; evaluated against the same attack),
            ``ar_ddpg`` (learned adversary, Tessler et al. 2019) or ``ear_ddpg``
            (vertex adversary, Kim & Shibuya 2026).
        update_ratio: AR-DDPG's K, protagonist updates per adversary update.
        schedule: AR-DDPG's schedule. ``alternate`` (Tessler's code): every
            gradient step updates the critic and exactly one player, the adversary
            when ``step % (K + 1) == 0``; 10:1 and 1:1 then cost the same.
            ``extra``: the protagonist updates every step and the adversary once
            every K steps on top; this is the cost the paper's Table 1 implies
            (1:1 ≈ 1.78× 10:1).
        search: EAR-DDPG's vertex search: ``exhaustive``, ``sign`` or ``auto``
            (exhaustive up to 256 vertices, sign beyond; Humanoid needs it).
        max_vertices: exhaustive search limit (4096 = N ≤ 12).
        alpha_curriculum: EAR author's α schedule (off by default, not in the
            paper): α = min(alpha, curriculum_step · ⌊frames / curriculum_every⌋).
        curriculum_step: α increment of the curriculum.
        curriculum_every: frames between curriculum increments.
    """

    name: str = "ear_ddpg"
    update_ratio: int = 1
    schedule: str = "extra"
    search: str = "exhaustive"
    max_vertices: int = 4096
    alpha_curriculum: bool = False
    curriculum_step: float = 0.001
    curriculum_every: int = 5000


@dataclass
class EnvConfig:
    """The gymnasium env.

    Attributes:
        name: a gymnasium id with a continuous, bounded action space.
        max_episode_steps: override of the env's time limit (``None``: its own).
        reward_scale: multiplies rewards in the update only (returns are logged
            unscaled). EAR author: 0.01 (r/100); Tessler: 1.
        obs_norm: per-feature observation normalisation (``ObservationNorm``
            initialised from ``obs_norm_steps`` random steps, then frozen).
        obs_norm_steps: random steps used to initialise the normaliser.
        mass_scale: MuJoCo ``body_mass`` × factor (domain shift for training; the
            evaluation grid sets its own).
        friction_scale: MuJoCo ``geom_friction`` × factor.
        mass_bodies: body names whose mass is scaled (``None``: all bodies).
        friction_geoms: geom names whose friction is scaled (``None``: all geoms;
            Hopper's floor alone does nothing below 2.0, see the notes).
        scale_inertia: scale ``body_inertia`` with the mass (the AR papers do not).
    """

    name: str = "Hopper-v4"
    max_episode_steps: int | None = None
    reward_scale: float = 0.01
    obs_norm: bool = False
    obs_norm_steps: int = 1000
    mass_scale: float = 1.0
    friction_scale: float = 1.0
    mass_bodies: list[str] | None = None
    friction_geoms: list[str] | None = None
    scale_inertia: bool = False

    @property
    def perturbed(self) -> bool:
        """Whether the config asks for non-nominal MuJoCo parameters."""
        return (
            self.mass_scale != 1.0
            or self.friction_scale != 1.0
            or self.scale_inertia
            or self.mass_bodies is not None
            or self.friction_geoms is not None
        )


@dataclass
class NetworkConfig:
    """Actor, critic and adversary MLPs (EAR author: 400-300, ReLU actor, SiLU critic)."""

    actor_cells: list[int] = field(default_factory=lambda: [400, 300])
    critic_cells: list[int] = field(default_factory=lambda: [400, 300])
    actor_activation: str = "relu"
    critic_activation: str = "silu"


@dataclass
class OptimConfig:
    """Optimisers and the TD update (EAR author's values; Tessler: lr 1e-4/1e-3, batch 64, τ 0.01)."""

    actor_lr: float = 1e-4
    critic_lr: float = 5e-4
    adversary_lr: float = 1e-4
    critic_weight_decay: float = 0.0
    batch_size: int = 128
    gamma: float = 0.99
    tau: float = 0.005
    buffer_size: int = 500_000


@dataclass
class ExplorationConfig:
    """Exploration noise during collection (never during evaluation).

    Attributes:
        noise: ``gaussian`` (EAR author) or ``ou`` (Tessler: θ 0.15, σ 0.2, dt 0.01).
        target: ``mixed`` (noise on the executed mixed action, EAR author) or
            ``protagonist`` (on the protagonist's action before mixing, Tessler).
        sigma: noise scale.
        ou_theta: OU mean reversion.
        ou_dt: OU time step.
    """

    noise: str = "gaussian"
    target: str = "mixed"
    sigma: float = 0.1
    ou_theta: float = 0.15
    ou_dt: float = 0.01


@dataclass
class TrainConfig:
    """Budget and cadence, in env frames.

    Attributes:
        total_frames: env frames to collect in all.
        init_random_frames: uniform-random frames before the policy acts and
            learning starts (EAR author: 10,000).
        frames_per_batch: frames collected between update phases (50: both
            references do 50 env steps, then updates).
        utd_ratio: gradient steps per env frame (EAR author: 1; Tessler: 0.5).
        eval_every: frames between evaluations (0: only at the end).
        eval_episodes: episodes per evaluation.
        eval_adversary: also evaluate under the vertex adversary at the training α.
        checkpoint_every: frames between checkpoints (one is always written at the end).
        log_every: frames between metric rows.
    """

    total_frames: int = 1_000_000
    init_random_frames: int = 10_000
    frames_per_batch: int = 50
    utd_ratio: float = 1.0
    eval_every: int = 10_000
    eval_episodes: int = 5
    eval_adversary: bool = True
    checkpoint_every: int = 50_000
    log_every: int = 1_000


@dataclass
class LoggerConfig:
    """Where metrics go besides ``metrics.csv``.

    Attributes:
        backend: ``wandb`` (offline by default: ``wandb sync`` later), ``csv``
            (``metrics.csv`` only) or ``none`` (no metric files; ``result.json`` still).
        project: wandb project.
        mode: wandb mode; ``None`` reads ``WANDB_MODE`` and falls back to ``offline``.
    """

    backend: str = "wandb"
    project: str = "torchrl_robust"
    mode: str | None = None


@dataclass
class GridConfig:
    """The robustness grid an evaluation job runs (``checkpoint=<run dir>``).

    Cells are masses × frictions × perturbations; factors are relative to the
    nominal MuJoCo model. Perturbations: ``none``, ``random_action:p``,
    ``nr_random:α``, ``vertex:α`` (see :mod:`torchrl_robust.evaluation.grid`).

    Attributes:
        masses: body-mass factors (all bodies).
        frictions: friction factors (all geoms).
        perturbations: action perturbations.
        episodes: deterministic episodes per cell.
        seed: episode ``e`` of every cell and run uses env seed ``seed + e`` (paired).
        workers: processes sharing the cells (each builds its env once).
        scale_inertia: scale ``body_inertia`` with the mass.
    """

    masses: list[float] = field(default_factory=lambda: [1.0])
    frictions: list[float] = field(default_factory=lambda: [1.0])
    perturbations: list[str] = field(default_factory=lambda: ["none"])
    episodes: int = 10
    seed: int = 12_345
    workers: int = 2
    scale_inertia: bool = False


@dataclass
class Config:
    """The whole run.

    Attributes:
        alpha: the NR-MDP α used to train (AR/EAR-DDPG) and to attack at evaluation
            (all algorithms, DDPG included).
        seed: seeds torch, numpy, python and the envs.
        device: ``cpu``, ``cuda`` or ``auto`` (cuda when available).
        resume: continue from the run directory's last checkpoint if there is one.
        threads: torch intra-op threads (``0``: leave torch's default).
        compile: ``torch.compile`` the update's loss computation (forward and backward);
            the optimiser steps stay eager. ``none`` (default), ``default``, or
            ``reduce-overhead`` (which adds CUDA graphs on a CUDA device).
        checkpoint: a run directory (or a folder of them) to evaluate on ``grid``
            instead of training.
    """

    alpha: float = 0.1
    seed: int = 0
    device: str = "cpu"
    resume: bool = True
    threads: int = 1
    compile: str = "none"
    checkpoint: str | None = None
    grid: GridConfig = field(default_factory=GridConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)


def short_dirname(name: str, max_len: int = 96) -> str:
    """A folder name for a job: ``name`` made safe for Hydra and shells, shortened with a stable hash.

    Used as the ``${trr_dirname:...}`` resolver on ``hydra.job.override_dirname``:
    file names are limited to 255 bytes, and long override lists exceed that. Hydra's
    override syntax (``[``, ``]``, ``,``, ``=``, ``:``, quotes, braces, spaces) is
    taken out, so that the folder can be passed back as ``checkpoint=<folder>`` or
    swept over (``checkpoint=<a>,<b>``) unquoted.

    Examples:
        >>> short_dirname("algo-ddpg__seed-0")
        'algo-ddpg__seed-0'
        >>> short_dirname("network.actor_cells-[64,64]__grid.perturbations-[vertex:0.1]")
        'network.actor_cells-64_64__grid.perturbations-vertex-0.1'
        >>> len(short_dirname("x" * 400)) <= 96
        True
    """
    if not name:
        return "default"
    name = name.replace("/", "_")  # override values may be paths
    name = re.sub(r"[\[\]{}()'\" ]", "", name).replace(",", "_").replace(":", "-").replace("=", "-")
    if len(name) <= max_len:
        return name
    digest = hashlib.sha1(name.encode()).hexdigest()[:10]
    return f"{name[: max_len - 11]}-{digest}"


def compose_config(overrides: list[str] = (), config_dir: str | Path | None = None) -> Config:
    """Composes ``conf/config.yaml`` with Hydra overrides into a typed :class:`Config` (no CLI, no chdir).

    For notebooks, benchmarks and tests. ``config_dir`` defaults to the ``conf/``
    folder of a source checkout.

    Examples:
        >>> cfg = compose_config(["algo=ar_ddpg", "algo.update_ratio=10"])
        >>> cfg.algo.name, cfg.algo.update_ratio, cfg.env.name
        ('ar_ddpg', 10, 'Hopper-v4')
    """
    from hydra import compose, initialize_config_dir

    register_configs()
    config_dir = Path(config_dir) if config_dir is not None else Path(__file__).resolve().parents[1] / "conf"
    if not (config_dir / "config.yaml").exists():
        raise FileNotFoundError(f"no config.yaml in {config_dir}: pass config_dir=<your conf folder>.")
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    return to_config(cfg)


def to_config(cfg: Config | DictConfig | dict) -> Config:
    """A typed :class:`Config` from a composed ``DictConfig``, a plain dict or a saved ``config.yaml``.

    Unknown keys and wrong types raise here, as at compose time.

    Examples:
        >>> to_config({"alpha": 0.2, "algo": {"name": "ddpg"}}).algo.name
        'ddpg'
    """
    if isinstance(cfg, Config):
        return cfg
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(Config), cfg))


def _validate_grid(grid: GridConfig) -> None:
    from torchrl_robust.evaluation.grid import parse_perturbation

    for key in ("episodes", "workers"):
        if getattr(grid, key) < 1:
            raise ValueError(f"grid.{key}={getattr(grid, key)} must be >= 1.")
    for key in ("masses", "frictions"):
        values = list(getattr(grid, key))
        if not values or any(not v > 0 for v in values):
            raise ValueError(
                f"grid.{key}={values} must be a non-empty list of positive factors (1.0 = nominal)."
            )
    if not list(grid.perturbations):
        raise ValueError("grid.perturbations must not be empty (use [none] for the protagonist alone).")
    for p in grid.perturbations:
        parse_perturbation(p)


def register_configs() -> None:
    """Registers the schema as ``base_config`` in Hydra's ConfigStore, and the ``trr_*`` resolvers.

    ``${trr_basename:<path>}`` is a path's last component, e.g. for one evaluation job
    per run named after the run: ``'hydra.sweep.subdir="${trr_basename:${checkpoint}}"'``
    (stable when the list of runs grows, unlike the job number).
    """
    ConfigStore.instance().store(name="base_config", node=Config)
    if not OmegaConf.has_resolver("trr_dirname"):
        OmegaConf.register_new_resolver("trr_dirname", short_dirname)
    if not OmegaConf.has_resolver("trr_basename"):
        OmegaConf.register_new_resolver("trr_basename", lambda path: Path(str(path)).name)
    if not OmegaConf.has_resolver("trr_run_dir"):
        OmegaConf.register_new_resolver("trr_run_dir", run_dir_name)


def run_dir_name(checkpoint: str | None, env: str, algo: str, overrides: str) -> str:
    """The default ``hydra.run.dir``: a training run's folder, or an evaluation's next to none of them.

    Training: ``outputs/runs/<env>/<algo>/<overrides>`` (the same command resumes).
    Evaluation (``checkpoint`` set): ``outputs/eval/<checkpoint folder name>-<hash of its path>/<overrides>``,
    so it never writes into a training run's folder.

    Examples:
        >>> run_dir_name(None, "Hopper-v4", "ddpg", "seed-1")
        'outputs/runs/Hopper-v4/ddpg/seed-1'
        >>> run_dir_name("outputs/runs/Hopper-v4/ddpg/seed-1", "Hopper-v4", "ear_ddpg", "").split("/")[:2]
        ['outputs', 'eval']
    """
    if checkpoint:
        digest = hashlib.sha1(str(Path(checkpoint).resolve()).encode()).hexdigest()[:8]
        return f"outputs/eval/{short_dirname(Path(checkpoint).name, 48)}-{digest}/{short_dirname(overrides)}"
    return f"outputs/runs/{env}/{algo}/{short_dirname(overrides)}"


# Keys that may change between a run and its resume: they do not change what is trained.
RESUMABLE_KEYS = ("resume", "device", "threads", "compile", "logger", "checkpoint", "grid")


def config_differences(saved: dict, current: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two config containers (ignoring ``RESUMABLE_KEYS``)."""
    diffs = []
    for key in sorted(set(saved) | set(current)):
        dotted = f"{prefix}{key}"
        if not prefix and key in RESUMABLE_KEYS:
            continue
        a, b = saved.get(key), current.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs.extend(config_differences(a, b, f"{dotted}."))
        elif a != b:
            diffs.append(f"{dotted}: {a!r} -> {b!r}")
    return diffs


def _choice(value: Any, allowed: tuple[str, ...], key: str) -> None:
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not one of {list(allowed)}.")


def validate_config(cfg: Config) -> None:
    """Rejects bad values with a message naming the key; called before any work.

    Raises:
        ValueError: naming the offending key and value.
    """
    import gymnasium as gym

    from torchrl_robust.modules.mixing import check_alpha

    check_alpha(cfg.alpha, "alpha")
    _choice(cfg.compile, COMPILE_MODES, "compile")
    _choice(cfg.algo.name, ALGORITHMS, "algo.name")
    _choice(cfg.algo.schedule, SCHEDULES, "algo.schedule")
    _choice(cfg.algo.search, SEARCH_STRATEGIES, "algo.search")
    _choice(cfg.exploration.noise, ("gaussian", "ou"), "exploration.noise")
    _choice(cfg.exploration.target, ("mixed", "protagonist"), "exploration.target")
    _choice(cfg.logger.backend, ("wandb", "csv", "none"), "logger.backend")
    _choice(cfg.device, ("cpu", "cuda", "auto"), "device")
    for key in ("actor_activation", "critic_activation"):
        _choice(getattr(cfg.network, key), ACTIVATIONS, f"network.{key}")
    if cfg.algo.update_ratio < 1:
        raise ValueError(
            f"algo.update_ratio={cfg.algo.update_ratio} must be >= 1 (K protagonist updates per "
            "adversary update: 10 for 10:1, 1 for 1:1)."
        )
    if cfg.env.name not in gym.registry:
        raise ValueError(
            f"env.name={cfg.env.name!r} is not a registered gymnasium env; pick one of the env "
            "group's configs (Hopper-v4, Walker2d-v4, HalfCheetah-v4, Ant-v4, Humanoid-v4, Pendulum-v1)."
        )
    positive = {
        "train.total_frames": cfg.train.total_frames,
        "train.frames_per_batch": cfg.train.frames_per_batch,
        "train.eval_episodes": cfg.train.eval_episodes,
        "train.checkpoint_every": cfg.train.checkpoint_every,
        "train.log_every": cfg.train.log_every,
        "optim.batch_size": cfg.optim.batch_size,
        "optim.buffer_size": cfg.optim.buffer_size,
    }
    for key, value in positive.items():
        if not value > 0:
            raise ValueError(f"{key}={value} must be positive.")
    if cfg.exploration.sigma < 0:
        raise ValueError(f"exploration.sigma={cfg.exploration.sigma} must be >= 0.")
    if cfg.exploration.noise == "ou" and cfg.exploration.target == "mixed":
        raise ValueError(
            "exploration.noise='ou' with exploration.target='mixed' is not supported: OU noise is "
            "applied to the protagonist's action (Tessler); use exploration.target=protagonist, or "
            "exploration.noise=gaussian for noise on the mixed action (EAR author)."
        )
    for key in ("mass_scale", "friction_scale"):
        if not getattr(cfg.env, key) > 0:
            raise ValueError(f"env.{key}={getattr(cfg.env, key)} must be a positive factor (1.0 = nominal).")
    if cfg.train.total_frames % cfg.train.frames_per_batch:
        raise ValueError(
            f"train.total_frames={cfg.train.total_frames} is not a multiple of train.frames_per_batch="
            f"{cfg.train.frames_per_batch}: the collector would overshoot; round it."
        )
    if cfg.optim.buffer_size < cfg.optim.batch_size:
        raise ValueError(
            f"optim.buffer_size={cfg.optim.buffer_size} is smaller than optim.batch_size="
            f"{cfg.optim.batch_size}: no batch could ever be sampled."
        )
    if cfg.train.init_random_frames >= cfg.train.total_frames:
        raise ValueError(
            f"train.init_random_frames={cfg.train.init_random_frames} >= train.total_frames="
            f"{cfg.train.total_frames}: the run would never learn; lower it or raise the budget."
        )
    for key in ("actor_lr", "critic_lr", "adversary_lr"):
        if not getattr(cfg.optim, key) > 0:
            raise ValueError(f"optim.{key}={getattr(cfg.optim, key)} must be positive.")
    if cfg.optim.critic_weight_decay < 0:
        raise ValueError(f"optim.critic_weight_decay={cfg.optim.critic_weight_decay} must be >= 0.")
    if not cfg.env.reward_scale > 0:
        raise ValueError(f"env.reward_scale={cfg.env.reward_scale} must be positive (1.0 = unscaled).")
    if cfg.env.max_episode_steps is not None and cfg.env.max_episode_steps < 1:
        raise ValueError(f"env.max_episode_steps={cfg.env.max_episode_steps} must be >= 1 (or null).")
    if cfg.algo.max_vertices < 1:
        raise ValueError(f"algo.max_vertices={cfg.algo.max_vertices} must be >= 1.")
    if cfg.algo.alpha_curriculum and not (cfg.algo.curriculum_step > 0 and cfg.algo.curriculum_every > 0):
        raise ValueError(
            f"algo.curriculum_step={cfg.algo.curriculum_step} and algo.curriculum_every="
            f"{cfg.algo.curriculum_every} must be positive with algo.alpha_curriculum=true."
        )
    _validate_grid(cfg.grid)
    for key in ("init_random_frames", "eval_every"):
        if getattr(cfg.train, key) < 0:
            raise ValueError(f"train.{key}={getattr(cfg.train, key)} must be >= 0.")
    if not cfg.train.utd_ratio > 0:
        raise ValueError(f"train.utd_ratio={cfg.train.utd_ratio} must be positive.")
    if not 0 < cfg.optim.gamma <= 1 or not 0 < cfg.optim.tau <= 1:
        raise ValueError(f"optim.gamma={cfg.optim.gamma} and optim.tau={cfg.optim.tau} must be in (0, 1].")
