"""Typed configuration schema for the trainer, registered in Hydra's ConfigStore.

The YAML files under ``conf/`` fill these dataclasses; because the schema is
structured, a typo (``algo.alpah=0.1``) or a wrong type fails at compose time,
a choice outside its :class:`~enum.Enum` (``algo.schedule=sometimes``) fails there
too, and :func:`validate_config` rejects bad values (α outside ``[0, 1]``,
``update_ratio < 1``, an unknown env) before any work starts.

Each algorithm has its own schema (:class:`DDPGConfig`, :class:`ARDDPGConfig`,
:class:`EARDDPGConfig`, all :class:`AlgoConfig`), registered in the ``algo`` config
group, so ``algo=ddpg algo.update_ratio=10`` is an unknown key, not a silent no-op.
This module is the bottom layer of the application: it imports nothing of the
package but the mixing-coefficient check.

Defaults follow the EAR-DDPG author's code (johnny-kim11/Accelerating-Action-
Robust-Deep-Deterministic-Policy-Gradient) unless a comment names another source;
DDPG, AR-DDPG and EAR-DDPG share everything but the ``algo`` group, so a
comparison measures the algorithm and nothing else.
"""

from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict

__all__ = [
    "ALGO_CONFIGS",
    "PERTURBATION_KINDS",
    "ARDDPGConfig",
    "ARSACConfig",
    "ARTD3Config",
    "Activation",
    "AlgoConfig",
    "Config",
    "DDPGConfig",
    "Device",
    "EARDDPGConfig",
    "EARSACConfig",
    "EARTD3Config",
    "EnvConfig",
    "ExplorationConfig",
    "GridConfig",
    "LoggerBackend",
    "LoggerConfig",
    "NetworkConfig",
    "Noise",
    "NoiseTarget",
    "OptimConfig",
    "RobustAlgoConfig",
    "SACConfig",
    "Schedule",
    "Search",
    "TD3Config",
    "TrainConfig",
    "algo_label_of",
    "compose_config",
    "config_differences",
    "config_to_dict",
    "parse_perturbation",
    "register_configs",
    "short_dirname",
    "to_config",
    "validate_config",
]

COMPILE_MODES = ("none", "default", "reduce-overhead")  # a str: "reduce-overhead" is no Enum name


class _Choice(str, Enum):
    """An Enum whose members are their own strings: ``Schedule.extra == "extra"``, ``f"{m}"`` is the value.

    OmegaConf rejects any other value at compose time, naming the valid ones.
    """

    def __str__(self) -> str:
        return self.value

    __format__ = str.__format__


class Schedule(_Choice):
    """AR-DDPG's update schedule (see :class:`ARDDPGConfig`)."""

    alternate = "alternate"
    extra = "extra"


class Search(_Choice):
    """The vertex search (see :class:`~torchrl_robust.VertexAdversaryModule`)."""

    exhaustive = "exhaustive"
    sign = "sign"
    auto = "auto"


class Noise(_Choice):
    """Exploration noise kind."""

    gaussian = "gaussian"
    ou = "ou"


class NoiseTarget(_Choice):
    """Which action the exploration noise is added to."""

    mixed = "mixed"
    protagonist = "protagonist"


class Activation(_Choice):
    """MLP activations."""

    relu = "relu"
    tanh = "tanh"
    silu = "silu"
    elu = "elu"


class Device(_Choice):
    """Where the networks run (``auto``: cuda when available)."""

    cpu = "cpu"
    cuda = "cuda"
    auto = "auto"


class LoggerBackend(_Choice):
    """Where metrics go besides ``result.json``."""

    wandb = "wandb"
    csv = "csv"
    none = "none"


@dataclass
class AlgoConfig:
    """The base of every algorithm's schema: its registered ``name``.

    The ``algo`` config group selects one subclass; its fields are that algorithm's
    knobs only. :mod:`torchrl_robust.algorithms` maps ``name`` to the algorithm object.

    Attributes:
        name: the registered algorithm, set by ``algo=<name>`` (choose with ``algo=``, not
            ``algo.name=``: the name must match the selected schema).
    """

    name: str = MISSING
    #: the algorithm's name in tables and plots (``"EAR-DDPG"``); :meth:`label_of` adds its configuration.
    #: Here, with the schema, not with the algorithm object: a summary or report labels runs from their
    #: records without importing torch.
    display_name: ClassVar[str] = ""

    @classmethod
    def label_of(cls, info: Mapping[str, Any]) -> str:
        """The display label of a run of this algorithm from its ``result.json`` / ``grid.json`` run info.

        Examples:
            >>> DDPGConfig.label_of({"algo": "ddpg"})
            'DDPG'
        """
        return cls.display_name or str(info["algo"])  # a schema without a display name: the algo's name


@dataclass
class DDPGConfig(AlgoConfig):
    """Nominal DDPG: trains with α = 0, no adversary; evaluated against the attack at ``alpha``.

    Examples:
        >>> compose_config(["algo=ddpg"]).algo
        DDPGConfig(name='ddpg')
    """

    name: str = "ddpg"
    display_name: ClassVar[str] = "DDPG"


@dataclass
class RobustAlgoConfig(AlgoConfig):
    """What every action-robust algorithm shares: the α curriculum.

    Attributes:
        alpha_curriculum: EAR author's α schedule (off by default, not in the
            paper): α = min(alpha, curriculum_step · ⌊frames / curriculum_every⌋).
        curriculum_step: α increment of the curriculum.
        curriculum_every: frames between curriculum increments.
    """

    alpha_curriculum: bool = False
    curriculum_step: float = 0.001
    curriculum_every: int = 5000


@dataclass
class ARDDPGConfig(RobustAlgoConfig):
    """AR-DDPG (Tessler et al. 2019): a learned adversary actor.

    Attributes:
        update_ratio: K, protagonist updates per adversary update.
        schedule: ``alternate`` (Tessler's code): every gradient step updates the
            critic and exactly one player, the adversary when ``step % (K + 1) == 0``;
            10:1 and 1:1 then cost the same. ``extra``: the protagonist updates every
            step and the adversary once every K steps on top; this is the cost the
            paper's Table 1 implies (1:1 ≈ 1.78× 10:1).

    Examples:
        >>> algo = compose_config(["algo=ar_ddpg", "algo.update_ratio=10"]).algo
        >>> algo.update_ratio, algo.schedule.value, algo.alpha_curriculum
        (10, 'extra', False)
    """

    name: str = "ar_ddpg"
    display_name: ClassVar[str] = "AR-DDPG"
    update_ratio: int = 1
    schedule: Schedule = Schedule.extra

    @classmethod
    def label_of(cls, info: Mapping[str, Any]) -> str:
        """``"AR-DDPG (10:1)"``; the ``alternate`` schedule is named, so it is never pooled with ``extra``.

        Examples:
            >>> ARDDPGConfig.label_of({"algo": "ar_ddpg", "update_ratio": 1, "schedule": "alternate"})
            'AR-DDPG (1:1, alternate)'
        """
        ratio = f"{info['update_ratio']}:1" if info.get("update_ratio") else ""
        alternate = "alternate" if info.get("schedule") == Schedule.alternate else ""
        parts = [p for p in (ratio, alternate) if p]
        return f"{cls.display_name} ({', '.join(parts)})" if parts else cls.display_name


@dataclass
class EARDDPGConfig(RobustAlgoConfig):
    """EAR-DDPG (Kim & Shibuya 2026): the worst vertex of the action box, no adversary network.

    Attributes:
        search: ``exhaustive``, ``sign`` or ``auto`` (exhaustive up to 256 vertices,
            sign beyond; Humanoid needs it).
        max_vertices: exhaustive search limit (4096 = N ≤ 12).

    Examples:
        >>> algo = compose_config(["algo=ear_ddpg", "algo.search=sign"]).algo
        >>> algo.search.value, algo.max_vertices
        ('sign', 4096)
    """

    name: str = "ear_ddpg"
    display_name: ClassVar[str] = "EAR-DDPG"
    search: Search = Search.exhaustive
    max_vertices: int = 4096


@dataclass
class TD3Config(AlgoConfig):
    """TD3 (Fujimoto et al., ICML 2018): twin critics, clipped double-Q, target smoothing, delayed actor.

    Trains at α = 0 like DDPG. ``policy_noise`` and ``noise_clip`` are in action-box
    units: the loss gets ``value · (high - low) / 2`` per dimension, so on a ``[-1, 1]``
    box they are TD3's 0.2 and 0.5, and on ``[-m, m]`` Fujimoto's ``value · max_action``.

    Attributes:
        policy_delay: critic steps per actor step; the target networks are soft-updated
            on the actor's steps only (TorchRL's sota TD3, Fujimoto's code).
        policy_noise: std of the target policy smoothing noise, in half-widths of the box.
        noise_clip: clip of that noise, in half-widths of the box.
        vmap_critics: evaluate the twin critics in one ``torch.vmap`` call (``true``, TorchRL's
            default) or in a loop (``false``: TorchRL's ``deactivate_vmap``, the same numbers to
            rounding). ``null`` (default): vmap on CUDA, the loop elsewhere, where it is faster
            (about 11% of a TD3 update at 256-256 on one CPU thread, ``benchmarks/profile_update.py``).

    Examples:
        >>> algo = compose_config(["algo=td3"]).algo
        >>> algo.policy_delay, algo.policy_noise, algo.noise_clip, algo.vmap_critics
        (2, 0.2, 0.5, None)
    """

    name: str = "td3"
    display_name: ClassVar[str] = "TD3"
    policy_delay: int = 2
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    vmap_critics: bool | None = None


@dataclass
class ARTD3Config(ARDDPGConfig, TD3Config):
    """AR-TD3: AR-DDPG's learned adversary (ratio, schedule, α curriculum) on TD3's twin critics.

    Examples:
        >>> algo = compose_config(["algo=ar_td3", "algo.update_ratio=10"]).algo
        >>> algo.update_ratio, algo.policy_delay, algo_label_of({"algo": "ar_td3", "update_ratio": 10})
        (10, 2, 'AR-TD3 (10:1)')
    """

    name: str = "ar_td3"
    display_name: ClassVar[str] = "AR-TD3"


@dataclass
class EARTD3Config(EARDDPGConfig, TD3Config):
    """EAR-TD3: EAR-DDPG's vertex adversary (search, max_vertices, α curriculum) on TD3's twin critics.

    Examples:
        >>> algo = compose_config(["algo=ear_td3"]).algo
        >>> algo.search.value, algo.policy_delay
        ('exhaustive', 2)
    """

    name: str = "ear_td3"
    display_name: ClassVar[str] = "EAR-TD3"


@dataclass
class SACConfig(AlgoConfig):
    """SAC (Haarnoja et al., 2018; the v2 loss): twin critics, a ``TanhNormal`` policy, a learned temperature.

    Trains at α = 0 like DDPG. SAC explores by sampling its own policy: the ``exploration``
    group's additive noise is not used (the collector samples ``π(·|s)``; evaluation runs the
    deterministic action, the squashed mean). The temperature ``τ`` weighs the entropy term
    (TorchRL's ``SACLoss`` calls it ``alpha``; here ``alpha`` is the NR-MDP mixing coefficient).

    Attributes:
        temperature_init: the initial temperature (TorchRL's ``alpha_init``).
        temperature_lr: Adam's learning rate for ``log τ`` (TorchRL's sota SAC: 3e-4).
        learn_temperature: tune ``τ`` towards ``target_entropy`` (SAC v2); ``false`` keeps
            ``temperature_init``.
        target_entropy: the entropy target; ``null`` is ``-dim(A)`` (TorchRL's ``"auto"``).
        scale_lb: the policy's smallest pre-tanh standard deviation (TorchRL's sota SAC: 0.1).
        vmap_critics: the twin critics in one ``torch.vmap`` call or a loop, as
            ``TD3Config.vmap_critics`` (``null``: vmap on CUDA, the loop elsewhere).

    Examples:
        >>> overrides = ["algo=sac", "algo.learn_temperature=false", "algo.temperature_init=0.2"]
        >>> algo = compose_config(overrides).algo
        >>> algo.learn_temperature, algo.temperature_init, algo.target_entropy
        (False, 0.2, None)
    """

    name: str = "sac"
    display_name: ClassVar[str] = "SAC"
    temperature_init: float = 1.0
    temperature_lr: float = 3e-4
    learn_temperature: bool = True
    target_entropy: float | None = None
    scale_lb: float = 0.1
    vmap_critics: bool | None = None


@dataclass
class ARSACConfig(ARDDPGConfig, SACConfig):
    """AR-SAC: AR-DDPG's learned adversary (ratio, schedule, α curriculum) against SAC's protagonist.

    Examples:
        >>> algo = compose_config(["algo=ar_sac", "algo.schedule=alternate"]).algo
        >>> algo.update_ratio, algo.schedule.value, algo.temperature_lr
        (1, 'alternate', 0.0003)
    """

    name: str = "ar_sac"
    display_name: ClassVar[str] = "AR-SAC"


@dataclass
class EARSACConfig(EARDDPGConfig, SACConfig):
    """EAR-SAC: EAR-DDPG's vertex adversary (search, max_vertices, α curriculum) against SAC's protagonist.

    Examples:
        >>> algo = compose_config(["algo=ear_sac"]).algo
        >>> algo.search.value, algo.learn_temperature
        ('exhaustive', True)
    """

    name: str = "ear_sac"
    display_name: ClassVar[str] = "EAR-SAC"


#: name -> schema; the ``algo`` config group's ``<name>_schema`` nodes (listed in the config reference)
#:
#: :meta hide-value:
ALGO_CONFIGS: dict[str, type[AlgoConfig]] = {
    c.name: c
    for family in (
        (DDPGConfig, ARDDPGConfig, EARDDPGConfig),
        (TD3Config, ARTD3Config, EARTD3Config),
        (SACConfig, ARSACConfig, EARSACConfig),
    )
    for c in family
}


def algo_label_of(info: Mapping[str, Any]) -> str:
    """The display label of a recorded run (``result.json`` / ``grid.json`` run info with ``algo``).

    Unknown algorithm names are shown as they are. Its schema's :meth:`AlgoConfig.label_of`: no torch.

    Examples:
        >>> algo_label_of({"algo": "ar_ddpg", "update_ratio": 10, "schedule": "extra"})
        'AR-DDPG (10:1)'
    """
    schema = ALGO_CONFIGS.get(str(info["algo"]))
    return str(info["algo"]) if schema is None else schema.label_of(info)


# fields every algorithm's config carried before the per-algorithm schemas (checkpoints
# and records written before then): dropped where the algorithm has no such field
_LEGACY_ALGO_FIELDS = (
    "update_ratio", "schedule", "search", "max_vertices", "alpha_curriculum", "curriculum_step",
    "curriculum_every",
)  # fmt: skip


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
    """Actor, critic and adversary MLPs (EAR author: 400-300, ReLU actor, SiLU critic).

    Attributes:
        actor_cells: hidden layer widths of the actor (and of AR's adversary actor, which
            has the protagonist's architecture).
        critic_cells: hidden layer widths of the critic (each of TD3's twin critics).
        actor_activation: the actor's hidden activation (its output is a tanh into the box).
        critic_activation: the critic's hidden activation.
        critic_layer_norm: Linear → LayerNorm → activation in every hidden layer of the
            critic (Tessler et al.'s code). ``run.py`` turned it on from the first study's
            fixes until 2026-12-21 (``+preset=defaults_v2``: it cut DDPG's overestimation on
            Hopper-v4 at 64-64 from 24–183× to 8–9×, ``docs/results/learning/``); today's
            ``conf/config.yaml`` sets the field's plain 256-256 ReLU critic, which stays
            calibrated without it (``benchmarks/learning_ladder/``).
    """

    actor_cells: list[int] = field(default_factory=lambda: [400, 300])
    critic_cells: list[int] = field(default_factory=lambda: [400, 300])
    actor_activation: Activation = Activation.relu
    critic_activation: Activation = Activation.silu
    critic_layer_norm: bool = False


@dataclass
class OptimConfig:
    """Optimisers and the TD update (EAR author's values; Tessler: lr 1e-4/1e-3, batch 64, τ 0.01).

    Attributes:
        actor_lr: Adam learning rate of the protagonist actor.
        critic_lr: Adam learning rate of the critic (both of TD3's).
        adversary_lr: Adam learning rate of AR's adversary actor.
        critic_weight_decay: Adam weight decay of the critic.
        batch_size: transitions per gradient step.
        gamma: the discount γ.
        tau: soft target update rate τ (Polyak: ``target ← (1-τ)·target + τ·online``).
        buffer_size: replay buffer capacity, in transitions.
    """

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

    noise: Noise = Noise.gaussian
    target: NoiseTarget = NoiseTarget.mixed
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

    backend: LoggerBackend = LoggerBackend.wandb
    project: str = "torchrl_robust"
    mode: str | None = None


@dataclass
class GridConfig:
    """The robustness grid an evaluation job runs (``checkpoint=<run dir>``).

    Cells are masses × frictions × perturbations; factors are relative to the
    nominal MuJoCo model. Perturbations: ``none``, ``random_action:p``,
    ``nr_random:α``, ``vertex:α``, ``judge_vertex:α`` (see :mod:`torchrl_robust.evaluation.grid`).

    Attributes:
        masses: body-mass factors (all bodies).
        frictions: friction factors (all geoms).
        perturbations: action perturbations.
        episodes: deterministic episodes per cell.
        seed: episode ``e`` of every cell and run uses env seed ``seed + e`` (paired).
        workers: processes sharing the cells (each builds its env once).
        scale_inertia: scale ``body_inertia`` with the mass.
        allow_incomplete: let runs that did not finish (an interrupted run's last
            checkpoint) into the means and comparisons; by default they are evaluated,
            listed with ``status=unfinished`` and left out.
        judge: a finished training run's folder whose critic the ``judge_vertex:α`` cells
            search for the worst vertex: one fixed critic, trained independently of the runs
            evaluated, so that a policy's own (perhaps overestimating) critic cannot make it
            look unattackable. Required by ``judge_vertex`` cells; same env, no obs_norm.
    """

    masses: list[float] = field(default_factory=lambda: [1.0])
    frictions: list[float] = field(default_factory=lambda: [1.0])
    perturbations: list[str] = field(default_factory=lambda: ["none"])
    episodes: int = 10
    seed: int = 12_345
    workers: int = 2
    scale_inertia: bool = False
    allow_incomplete: bool = False
    judge: str | None = None


@dataclass
class Config:
    """The whole run.

    Attributes:
        alpha: the NR-MDP α used to train (AR/EAR-DDPG) and to attack at evaluation
            (all algorithms, DDPG included).
        seed: seeds torch, numpy, python and the envs.
        seeds: train these seeds of the configuration in one process instead of ``seed``
            (seed-vectorised: ``S`` envs, the ``S`` networks stacked, one batched update;
            see :mod:`torchrl_robust.trainers.seed_stack`). Seed ``s`` writes an ordinary run
            folder ``<run dir>/seed-<s>/``, the one a single run with ``seed=s`` would fill.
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
    seeds: list[int] | None = None
    device: Device = Device.cpu
    resume: bool = True
    threads: int = 1
    compile: str = "none"
    checkpoint: str | None = None
    grid: GridConfig = field(default_factory=GridConfig)
    # the base type, so that the algo group can merge any algorithm's schema in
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
    if not isinstance(cfg, DictConfig):
        cfg = OmegaConf.create(cfg)
    base = OmegaConf.structured(Config)
    algo = OmegaConf.select(cfg, "algo")
    if algo is not None and OmegaConf.get_type(algo) in (dict, None, AlgoConfig):
        # a plain container (a saved config.yaml, a dict): give it its algorithm's schema
        name = OmegaConf.select(cfg, "algo.name")
        if name not in ALGO_CONFIGS:
            raise ValueError(f"algo.name={name!r} is not one of {sorted(ALGO_CONFIGS)}.")
        schema = ALGO_CONFIGS[name]
        cfg = cfg.copy()
        with open_dict(cfg):
            for key in _LEGACY_ALGO_FIELDS:
                if key in cfg.algo and key not in schema.__dataclass_fields__:
                    del cfg.algo[key]
        base = OmegaConf.merge(base, {"algo": OmegaConf.structured(schema)})
    merged = OmegaConf.merge(base, cfg)
    unknown = _unknown_keys(merged)
    if unknown:
        # Hydra's ``+key=value`` force-adds keys past the schema, and to_object would drop them
        raise ValueError(
            f"unknown config key(s) {unknown}: not in the schema (torchrl_robust.config); "
            "check the spelling, or the algo group (each algorithm has its own keys)."
        )
    return OmegaConf.to_object(merged)


def _unknown_keys(node: DictConfig, prefix: str = "") -> list[str]:
    import dataclasses
    import difflib

    found = []
    schema = OmegaConf.get_type(node)
    fields = {f.name for f in dataclasses.fields(schema)} if dataclasses.is_dataclass(schema) else None
    for key in node.keys():
        if fields is not None and key not in fields:
            close = difflib.get_close_matches(str(key), sorted(fields), n=1)
            found.append(f"{prefix}{key}" + (f" (did you mean {prefix}{close[0]}?)" if close else ""))
            continue
        child = node._get_node(key)
        if isinstance(child, DictConfig) and not child._is_missing() and not child._is_none():
            found.extend(_unknown_keys(child, f"{prefix}{key}."))
    return found


def config_to_dict(cfg: Config | DictConfig) -> dict[str, Any]:
    """A plain ``dict`` of ``cfg`` (Enum choices as strings): for ``config.yaml``, wandb and checkpoints.

    Examples:
        >>> config_to_dict(to_config({"algo": {"name": "ar_ddpg"}}))["algo"]
        {'name': 'ar_ddpg', 'alpha_curriculum': False, 'curriculum_step': 0.001, 'curriculum_every': 5000, \
'update_ratio': 1, 'schedule': 'extra'}
    """
    node = cfg if isinstance(cfg, DictConfig) else OmegaConf.structured(cfg)
    return OmegaConf.to_container(node, resolve=True, enum_to_str=True)


#: The action perturbations of an evaluation grid (``grid.perturbations``: ``kind`` or ``kind:level``).
PERTURBATION_KINDS = ("none", "random_action", "nr_random", "vertex", "judge_vertex")


def parse_perturbation(spec: str) -> tuple[str, float]:
    """``"vertex:0.1"`` → ``("vertex", 0.1)``; ``"none"`` → ``("none", 0.0)``.

    Kinds (see :mod:`torchrl_robust.evaluation.grid`): ``none``, ``random_action:p``,
    ``nr_random:α``, ``vertex:α``, ``judge_vertex:α``.

    Raises:
        ValueError: an unknown kind or a level outside ``[0, 1]``.

    Examples:
        >>> parse_perturbation("vertex:0.1"), parse_perturbation("none")
        (('vertex', 0.1), ('none', 0.0))
    """
    kind, _, level = str(spec).partition(":")
    if kind not in PERTURBATION_KINDS:
        raise ValueError(f"perturbation {spec!r}: kind {kind!r} is not one of {list(PERTURBATION_KINDS)}.")
    if kind == "none":
        return kind, 0.0
    try:
        value = float(level)
    except ValueError:
        raise ValueError(f"perturbation {spec!r} needs a level, e.g. '{kind}:0.1'.") from None
    if not 0 <= value <= 1:
        raise ValueError(f"perturbation {spec!r}: level {value} is outside [0, 1].")
    return kind, value


def _validate_grid(grid: GridConfig) -> None:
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
    kinds = {parse_perturbation(p)[0] for p in grid.perturbations}
    if "judge_vertex" in kinds and not grid.judge:
        raise ValueError(
            "grid.perturbations has judge_vertex cells but grid.judge is unset: set grid.judge=<a finished "
            "training run folder> whose critic searches the attack."
        )


def register_configs() -> None:
    """Registers the schema as ``base_config`` in Hydra's ConfigStore, and the ``trr_*`` resolvers.

    ``${trr_basename:<path>}`` is a path's last component, e.g. for one evaluation job
    per run named after the run: ``'hydra.sweep.subdir="${trr_basename:${checkpoint}}"'``
    (stable when the list of runs grows, unlike the job number).
    """
    store = ConfigStore.instance()
    store.store(name="base_config", node=Config)
    for name, schema in ALGO_CONFIGS.items():
        # conf/algo/<name>.yaml starts from it (``defaults: [/algo_schema/<name>@_here_, _self_]``); a group
        # of its own, so that the algo group lists only what `algo=` can select
        store.store(group="algo_schema", name=name, node=schema)
    if not OmegaConf.has_resolver("trr_dirname"):
        OmegaConf.register_new_resolver("trr_dirname", short_dirname)
    if not OmegaConf.has_resolver("trr_basename"):
        OmegaConf.register_new_resolver("trr_basename", lambda path: Path(str(path)).name)
    if not OmegaConf.has_resolver("trr_run_dir"):
        OmegaConf.register_new_resolver("trr_run_dir", run_dir_name)
    if not OmegaConf.has_resolver("trr_sweep_dir"):
        OmegaConf.register_new_resolver("trr_sweep_dir", sweep_dir_name)
    if not OmegaConf.has_resolver("trr_job_dir"):
        OmegaConf.register_new_resolver("trr_job_dir", job_dir_name)


# command-line keys that do not change what a sweep computes: left out of its folder's name
_SWEEP_NAME_IGNORED = (
    "hydra/launcher",
    "hydra.launcher.n_jobs",
    "logger",
    "logger.mode",
    "device",
    "threads",
)


def sweep_dir_name(task_overrides: list[str] | None) -> str:
    """The default ``hydra.sweep.dir``: a function of the sweep's command line, so a rerun resumes it.

    Each job's folder is a function of its own overrides too (:func:`job_dir_name`), and a
    training job resumes from its folder: rerunning a ``-m`` command continues every
    unfinished job and skips the finished ones (evaluation jobs reuse their ``grid.json``).

    Examples:
        >>> sweep_dir_name(["algo=ddpg,ear_ddpg", "seed=0,1", "hydra/launcher=local"])
        'outputs/multirun/algo-ddpg_ear_ddpg__seed-0_1'
        >>> sweep_dir_name([])
        'outputs/multirun/default'
    """
    kept = [o for o in task_overrides or [] if o.partition("=")[0].lstrip("+~") not in _SWEEP_NAME_IGNORED]
    return f"outputs/multirun/{short_dirname('__'.join(sorted(kept)).replace('=', '-'))}"


def job_dir_name(num: int, checkpoint: str | None, overrides: str) -> str:
    """A multirun job's folder under the sweep: ``<num>_<overrides>``, led by the run it evaluates.

    Examples:
        >>> job_dir_name(0, None, "algo-ddpg__seed-1")
        '0_algo-ddpg__seed-1'
        >>> job_dir_name(2, "outputs/runs/Hopper-v4/ddpg/seed-1", "grid.episodes-2")
        '2_seed-1__grid.episodes-2'
    """
    name = overrides if not checkpoint else "__".join(p for p in (Path(str(checkpoint)).name, overrides) if p)
    return f"{num}_{short_dirname(name)}"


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
    for key, value in (("env.name", env), ("algo.name", algo)):
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.:/-]*", str(value)) or ".." in str(value):
            # the run folder is built from it before any validation: never let it leave outputs/
            # (run.py refuses such a value earlier, in one line: torchrl_robust.app.check_command_line)
            raise ValueError(
                f"{key}={value!r} is not a plain id (like 'Hopper-v4'): refusing to make a run folder of it."
            )
    if checkpoint:
        digest = hashlib.sha1(str(Path(checkpoint).resolve()).encode()).hexdigest()[:8]
        return f"outputs/eval/{short_dirname(Path(checkpoint).name, 48)}-{digest}/{short_dirname(overrides)}"
    return f"outputs/runs/{short_dirname(str(env))}/{algo}/{short_dirname(overrides)}"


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


@functools.lru_cache(maxsize=32)
def _action_space(env_name: str) -> tuple[str, tuple[int, ...], bool]:
    """``(space class name, shape, finite bounds)`` of a gymnasium env's action space (one make per id)."""
    import gymnasium as gym
    import numpy as np

    from torchrl_robust.envs.quiet import quiet_env_construction

    with quiet_env_construction():
        env = gym.make(env_name)
    try:
        space = env.action_space
        bounded = isinstance(space, gym.spaces.Box) and bool(
            np.isfinite(space.low).all() and np.isfinite(space.high).all()
        )
        return type(space).__name__, tuple(getattr(space, "shape", None) or ()), bounded
    finally:
        env.close()


def _validate_action_space(cfg: Config) -> None:
    kind, shape, bounded = _action_space(cfg.env.name)
    if kind != "Box" or not bounded:
        raise ValueError(
            f"env.name={cfg.env.name!r} has a {kind} action space"
            f"{'' if kind != 'Box' else ' with infinite bounds'}: the NR-MDP mixes continuous actions "
            "inside a bounded box (its vertices are the adversary's choices), so pick an env with a "
            "bounded Box action space (Hopper-v4, Pendulum-v1, ...)."
        )
    algo = cfg.algo
    if isinstance(algo, EARDDPGConfig) and algo.search == Search.exhaustive:
        n = int(np.prod(shape)) if shape else 1
        if 2**n > algo.max_vertices:
            raise ValueError(
                f"algo.search=exhaustive over 2^{n} = {2**n} vertices ({cfg.env.name}) exceeds "
                f"algo.max_vertices={algo.max_vertices}: use algo.search=auto (exhaustive up to 256 "
                "vertices, the sign search beyond) or algo.search=sign, or raise algo.max_vertices."
            )


def validate_config(cfg: Config) -> None:
    """Rejects bad values with a message naming the key; called before any work.

    Raises:
        ValueError: naming the offending key and value.
    """
    import gymnasium as gym

    from torchrl_robust._checks import check_alpha

    check_alpha(cfg.alpha, "alpha")
    # the other choices are Enums: OmegaConf has rejected a bad one at compose time
    if cfg.compile not in COMPILE_MODES:
        raise ValueError(f"compile={cfg.compile!r} is not one of {list(COMPILE_MODES)}.")
    if type(cfg.algo) not in ALGO_CONFIGS.values():
        raise ValueError(
            f"algo={cfg.algo!r} is not one of the algorithms' schemas: select one with "
            f"algo=<{'|'.join(ALGO_CONFIGS)}>."
        )
    algo = cfg.algo
    if isinstance(algo, ARDDPGConfig) and algo.update_ratio < 1:
        raise ValueError(
            f"algo.update_ratio={algo.update_ratio} must be >= 1 (K protagonist updates per "
            "adversary update: 10 for 10:1, 1 for 1:1)."
        )
    if type(algo) is not ALGO_CONFIGS.get(algo.name):
        schema = next(n for n, c in ALGO_CONFIGS.items() if c is type(algo))
        raise ValueError(
            f"algo.name={algo.name!r} does not match the selected algorithm ({schema}): choose the "
            f"algorithm with algo=<name> (e.g. algo={algo.name}), not algo.name=."
        )
    if not 0 <= cfg.seed < 2**32:
        raise ValueError(f"seed={cfg.seed} must be in [0, 2**32 - 1] (numpy's and gymnasium's seed range).")
    if cfg.env.name not in gym.registry:
        raise ValueError(
            f"env.name={cfg.env.name!r} is not a registered gymnasium env; pick one of the env "
            "group's configs (env=Hopper-v4, env=Walker2d-v5, ...) or a registered gymnasium id."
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
    if cfg.exploration.noise == Noise.ou and cfg.exploration.target == NoiseTarget.mixed:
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
    if isinstance(algo, TD3Config):
        if algo.policy_delay < 1:
            raise ValueError(
                f"algo.policy_delay={algo.policy_delay} must be >= 1 (critic steps per actor step; TD3: 2)."
            )
        for key in ("policy_noise", "noise_clip"):
            if getattr(algo, key) < 0:
                raise ValueError(f"algo.{key}={getattr(algo, key)} must be >= 0 (in half-widths of the box).")
    if isinstance(algo, SACConfig):
        for key in ("temperature_init", "temperature_lr", "scale_lb"):
            if not getattr(algo, key) > 0:
                raise ValueError(f"algo.{key}={getattr(algo, key)} must be positive.")
    if isinstance(algo, EARDDPGConfig) and algo.max_vertices < 1:
        raise ValueError(f"algo.max_vertices={algo.max_vertices} must be >= 1.")
    if (
        isinstance(algo, RobustAlgoConfig)
        and algo.alpha_curriculum
        and not (algo.curriculum_step > 0 and algo.curriculum_every > 0)
    ):
        raise ValueError(
            f"algo.curriculum_step={algo.curriculum_step} and algo.curriculum_every="
            f"{algo.curriculum_every} must be positive with algo.alpha_curriculum=true."
        )
    _validate_grid(cfg.grid)
    if cfg.seeds is not None:
        seeds = list(cfg.seeds)
        if not seeds or len(set(seeds)) != len(seeds) or any(not 0 <= s < 2**32 for s in seeds):
            raise ValueError(
                f"seeds={seeds} must be a non-empty list of distinct non-negative seeds: e.g. seeds=[0,1,2,3]"
            )
        if cfg.env.obs_norm:
            raise ValueError(
                "seeds=[...] with env.obs_norm=true is not supported: each seed would need its own "
                "observation statistics; train those seeds as single runs (seed=<s>), or env.obs_norm=false."
            )
    for key in ("init_random_frames", "eval_every"):
        if getattr(cfg.train, key) < 0:
            raise ValueError(f"train.{key}={getattr(cfg.train, key)} must be >= 0.")
    if not cfg.train.utd_ratio > 0:
        raise ValueError(f"train.utd_ratio={cfg.train.utd_ratio} must be positive.")
    if not 0 < cfg.optim.gamma <= 1 or not 0 < cfg.optim.tau <= 1:
        raise ValueError(f"optim.gamma={cfg.optim.gamma} and optim.tau={cfg.optim.tau} must be in (0, 1].")
    _validate_action_space(cfg)  # last: it builds the env once per id (cached)
