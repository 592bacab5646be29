"""``make_*`` factories: envs, networks, losses, collector, buffer, optimisers.

Each takes the typed config (or the pieces it needs), so another TorchRL
pipeline can reuse any of them without the trainer. What differs between
algorithms is asked of the run's :class:`~torchrl_robust.algorithms.Algorithm`;
the training α is one :class:`~torchrl_robust.AlphaSchedule` that the env
transform, the losses and the adversary all read.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    EnvBase,
    GymEnv,
    GymWrapper,
    InitTracker,
    ObservationNorm,
    RewardSum,
    TransformedEnv,
)
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, ValueOperator
from torchrl.objectives import LossModule

from torchrl_robust.algorithms import Algorithm, make_algorithm
from torchrl_robust.config import Config, Device, EnvConfig, Noise, NoiseTarget
from torchrl_robust.envs.action_mix import ActionMixTransform
from torchrl_robust.envs.mujoco_params import MujocoPerturbation
from torchrl_robust.envs.quiet import quiet_env_construction
from torchrl_robust.modules.alpha import AlphaSchedule
from torchrl_robust.modules.networks import make_actor, make_critic
from torchrl_robust.modules.vertex_adversary import VertexAdversaryModule
from torchrl_robust.objectives import RobustDDPGLoss
from torchrl_robust.trainers.seed_buffer import PerSeedSampler

__all__ = [
    "Agent",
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
    "resolve_device",
    "sample_batch",
]


def resolve_device(name: str) -> torch.device:
    """``auto`` → cuda when available; ``cuda`` without a GPU raises a clear error."""
    if name == Device.auto:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == Device.cuda and not torch.cuda.is_available():
        raise RuntimeError("device=cuda but torch.cuda.is_available() is False: use device=cpu or auto.")
    return torch.device(str(name))


def make_env(
    cfg: EnvConfig,
    alpha: float | AlphaSchedule,
    *,
    noise_std: float = 0.0,
    obs_norm: ObservationNorm | None = None,
    perturbable: bool = False,
    track_init: bool = False,
    num_envs: int = 0,
) -> TransformedEnv:
    """A gymnasium env as an NR-MDP: float32 observations, episode return, ``ActionMixTransform``.

    Args:
        cfg: the env config.
        alpha: the mixing coefficient of the :class:`ActionMixTransform`: the run's
            training :class:`~torchrl_robust.AlphaSchedule`, or a number (evaluation envs).
        noise_std: Gaussian exploration noise on the mixed action (training env only).
        obs_norm: an initialised ``ObservationNorm`` to copy (so an eval env uses the
            training env's statistics); with ``cfg.obs_norm`` and none given, a new one
            is initialised from ``cfg.obs_norm_steps`` random steps.
        perturbable: add a :class:`MujocoPerturbation` even at nominal factors (so
            an evaluation can change them per cell); it is added anyway when the
            config asks for non-nominal MuJoCo parameters.
        track_init: add ``InitTracker`` (``is_init``), which OU exploration noise needs.
        num_envs: ``k > 0`` steps ``k`` copies in one in-process gymnasium ``SyncVectorEnv``
            (batch size ``[k]``): one TorchRL step and one policy call per ``k`` env steps,
            with every MuJoCo model reachable for perturbations. ``set_seed(s)`` seeds
            copy ``i`` with ``s + i``, as ``k`` single envs seeded ``s, s + 1, …`` would be.
    """
    with quiet_env_construction():
        return _make_env(cfg, alpha, noise_std, obs_norm, perturbable, track_init, num_envs)


def _make_env(
    cfg: EnvConfig,
    alpha: float | AlphaSchedule,
    noise_std: float,
    obs_norm: ObservationNorm | None,
    perturbable: bool,
    track_init: bool,
    num_envs: int,
) -> TransformedEnv:
    kwargs = {} if cfg.max_episode_steps is None else {"max_episode_steps": cfg.max_episode_steps}
    if num_envs > 0:
        import gymnasium as gym
        from gymnasium.vector import AutoresetMode, SyncVectorEnv

        # GymEnv(num_envs=k) would build an AsyncVectorEnv (models in subprocesses);
        # TorchRL accepts SAME_STEP or DISABLED auto-reset for a wrapped vector env.
        vec = SyncVectorEnv(
            [partial(gym.make, cfg.name, **kwargs)] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP
        )
        base = GymWrapper(vec)
    else:
        base = GymEnv(cfg.name, **kwargs)
    # InitTracker only where OU noise needs episode starts: every transform costs time at every step
    transforms = [DoubleToFloat(), RewardSum()] + ([InitTracker()] if track_init else [])
    norm = None
    if cfg.obs_norm:
        norm = ObservationNorm(in_keys=["observation"], standard_normal=True)
        if obs_norm is not None:
            norm.loc, norm.scale = obs_norm.loc.clone(), obs_norm.scale.clone()
        transforms.append(norm)
    if perturbable or cfg.perturbed:
        transforms.append(
            MujocoPerturbation(
                cfg.mass_scale,
                cfg.friction_scale,
                bodies=cfg.mass_bodies,
                geoms=cfg.friction_geoms,
                scale_inertia=cfg.scale_inertia,
            )
        )
    transforms.append(ActionMixTransform(alpha=alpha, noise_std=noise_std))
    # a vector env's GymWrapper is a TransformedEnv already (VecGymEnvTransform): merge into
    # it, as TorchRL does by default, without its warning about doing so
    env = TransformedEnv(base, Compose(*transforms), auto_unwrap=True)
    if norm is not None and obs_norm is None:
        norm.init_stats(num_iter=cfg.obs_norm_steps, reduce_dim=0, cat_dim=0)
    return env


def observation_norm(env: TransformedEnv) -> ObservationNorm | None:
    """The env's ``ObservationNorm``, if any (its statistics go into checkpoints)."""
    return next((t for t in env.transform if isinstance(t, ObservationNorm)), None)


def mix_transform(env: TransformedEnv) -> ActionMixTransform:
    """The env's :class:`ActionMixTransform` (to change α, e.g. for a curriculum or evaluation)."""
    for t in env.transform:
        if isinstance(t, ActionMixTransform):
            return t
    raise LookupError("the env has no ActionMixTransform")


@dataclass
class Agent:
    """The networks of a run.

    Attributes:
        actor: the protagonist.
        critic: ``Q(s, a)``.
        adversary: the training adversary the collector policy appends to the actor:
            a network (AR-DDPG), a vertex module (EAR-DDPG) or ``None`` (DDPG).
        attack: the test-time attack, for every algorithm: the worst vertex on the
            run's own critic (``search="auto"``), with its own constant α (the
            configured ``alpha``, whatever a curriculum is at), set per evaluation.
        spec: the protagonist's ``Bounded`` action spec.
    """

    actor: TensorDictSequential
    critic: ValueOperator
    adversary: TensorDictModuleBase | None
    attack: VertexAdversaryModule
    spec: Bounded


def make_agent(
    cfg: Config,
    env: EnvBase,
    device: torch.device,
    *,
    algorithm: Algorithm | None = None,
    alpha: AlphaSchedule | None = None,
) -> Agent:
    """Builds actor, critic, the algorithm's adversary and the test-time attack, on ``device``.

    Args:
        cfg: the run's config.
        env: an env built by :func:`make_env` (one real observation materialises lazy layers).
        device: where the networks live.
        algorithm: the run's algorithm object (default: ``make_algorithm(cfg.algo)``).
        alpha: the training α's owner (default: ``algorithm.alpha_schedule(cfg.alpha)``);
            pass the one the training env's transform reads.
    """
    algorithm = algorithm or make_algorithm(cfg.algo)
    alpha = alpha if alpha is not None else algorithm.alpha_schedule(cfg.alpha)
    spec = env.full_action_spec_unbatched["action"].to(device)
    actor = algorithm.make_actor(spec, cfg.network).to(device)
    critic = make_critic(cfg.network).to(device)
    td = env.reset().to(device)
    with torch.no_grad():  # materialise lazy layers with one real observation
        actor(td)
        critic(td)
    adversary = algorithm.make_adversary(critic=critic, spec=spec, network=cfg.network, alpha=alpha)
    if adversary is not None:
        adversary = adversary.to(device)
        with torch.no_grad():
            adversary(td)
    attack = VertexAdversaryModule(critic, spec, alpha=cfg.alpha, search="auto")
    return Agent(actor, critic, adversary, attack, spec)


def make_losses(
    cfg: Config, agent: Agent, alpha: AlphaSchedule, algorithm: Algorithm | None = None
) -> tuple[RobustDDPGLoss, LossModule | None]:
    """The protagonist/critic loss and, for a learned adversary, its loss (``algorithm.make_losses``)."""
    algorithm = algorithm or make_algorithm(cfg.algo)
    return algorithm.make_losses(agent.actor, agent.critic, agent.adversary, alpha, gamma=cfg.optim.gamma)


def make_exploration_policy(
    cfg: Config, agent: Agent, algorithm: Algorithm | None = None
) -> TensorDictSequential:
    """The collector policy: actor, optional protagonist noise, then the training adversary.

    Noise on the mixed action is applied by the env's ``ActionMixTransform``
    (``noise_std``), not here. An algorithm that explores by sampling its own policy
    (``algorithm.additive_exploration`` false: SAC) gets no noise module.
    """
    algorithm = algorithm or make_algorithm(cfg.algo)
    modules: list = [agent.actor]
    exp = cfg.exploration
    if algorithm.additive_exploration and exp.target == NoiseTarget.protagonist and exp.sigma > 0:
        if exp.noise == Noise.gaussian:
            modules.append(
                AdditiveGaussianModule(agent.spec, sigma_init=exp.sigma, sigma_end=exp.sigma, safe=True)
            )
        else:
            modules.append(
                OrnsteinUhlenbeckProcessModule(
                    agent.spec, eps_init=1.0, eps_end=1.0, theta=exp.ou_theta, sigma=exp.sigma, dt=exp.ou_dt
                )
            )
    if agent.adversary is not None:
        modules.append(agent.adversary)
    return TensorDictSequential(*modules)


def make_collector(cfg: Config, env: EnvBase, policy, *, frames_done: int, device: torch.device) -> Collector:
    """A single-process ``Collector`` for the frames still to collect (resume-aware)."""
    remaining = cfg.train.total_frames - frames_done
    return Collector(
        env,
        policy,
        frames_per_batch=cfg.train.frames_per_batch,
        total_frames=remaining,
        init_random_frames=max(0, cfg.train.init_random_frames - frames_done),
        policy_device=device,
        auto_register_policy_transforms=False,
    )


def make_replay_buffer(cfg: Config) -> TensorDictReplayBuffer:
    """A uniform replay buffer on a ``LazyTensorStorage`` (no prefetch thread: see the notes)."""
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.optim.buffer_size), batch_size=cfg.optim.batch_size
    )


def make_optimisers(
    cfg: Config, agent: Agent, algorithm: Algorithm | None = None, *, loss: LossModule | None = None
) -> dict[str, torch.optim.Optimizer]:
    """Adam per network (critic with its weight decay; the adversary network where one is learned).

    Fused Adam (one kernel over all of a network's tensors; same update as the default
    for-loop one to float rounding): a 64-64 critic's step takes 0.11 ms instead of 0.39 ms on
    this 2-core CPU (``benchmarks/README.md``, throughput levers).

    The critic's parameters are ``algorithm.critic_parameters(agent.critic, loss)``: the
    module's own for DDPG-style losses, the loss's twin critics for TD3 and SAC (pass ``loss``);
    ``algorithm.extra_optimisers(loss)`` adds SAC's temperature.
    """
    algorithm = algorithm or make_algorithm(cfg.algo)
    critic_params = algorithm.critic_parameters(agent.critic, loss)
    adam = partial(torch.optim.Adam, fused=True)
    opts = {
        "actor": adam(agent.actor.parameters(), lr=cfg.optim.actor_lr),
        "critic": adam(critic_params, lr=cfg.optim.critic_lr, weight_decay=cfg.optim.critic_weight_decay),
    }
    if algorithm.learned_adversary:
        opts["adversary"] = adam(agent.adversary.parameters(), lr=cfg.optim.adversary_lr)
    if loss is not None:  # stepped with the protagonist (SAC's temperature)
        for name, (params, lr) in algorithm.extra_optimisers(loss).items():
            opts[name] = adam(params, lr=lr)
    return opts


def sample_batch(buffer: TensorDictReplayBuffer) -> TensorDictBase:
    """A uniform batch (with replacement) read straight from the buffer's storage.

    What ``buffer.sample()`` returns for a ``RandomSampler`` (TorchRL's default) or a
    :class:`~torchrl_robust.trainers.seed_buffer.PerSeedSampler` buffer without transforms,
    minus the per-call bookkeeping (locks, the ``index`` entry, transform hooks): 0.12 ms
    instead of 0.27 ms for a batch of 128 on this CPU. Any other buffer goes through
    ``buffer.sample()``.
    """
    sampler = buffer.sampler
    if len(buffer.transform) or not isinstance(sampler, (RandomSampler, PerSeedSampler)):
        return buffer.sample()
    storage = buffer.storage
    if isinstance(sampler, PerSeedSampler):
        index, _ = sampler.sample(storage, buffer.batch_size)
    else:
        index = torch.randint(len(storage), (buffer.batch_size,))
    return storage._storage[index]
