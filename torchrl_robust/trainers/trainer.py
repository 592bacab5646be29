"""The training loop shared by DDPG, AR-DDPG and EAR-DDPG: collect, update, evaluate, checkpoint."""

from __future__ import annotations

import json
import math
import os
import random
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl import timeit
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_robust._files import save_yaml_atomic, write_text_atomic
from torchrl_robust.algorithms import make_algorithm
from torchrl_robust.config import (
    Config,
    Noise,
    NoiseTarget,
    config_differences,
    config_to_dict,
    to_config,
    validate_config,
)
from torchrl_robust.modules.mixing import mix_actions
from torchrl_robust.objectives import ForeachSoftUpdate
from torchrl_robust.trainers.checkpoint import CheckpointManager, get_rng_state, read_result, set_rng_state
from torchrl_robust.trainers.evaluation import attack_drop, critic_calibration, run_episodes
from torchrl_robust.trainers.factories import (
    make_agent,
    make_collector,
    make_env,
    make_exploration_policy,
    make_losses,
    make_optimisers,
    make_replay_buffer,
    observation_norm,
    resolve_device,
    sample_batch,
)
from torchrl_robust.trainers.lock import RunLock
from torchrl_robust.trainers.messages import (
    LearningClock,
    announce_start,
    log,
    progress_bar,
    start_learning_bar,
)
from torchrl_robust.trainers.metrics import MetricsLogger, wandb_grouping

__all__ = ["RunState", "Trainer", "evaluate_run", "train", "training_alpha"]


@dataclass
class RunState:
    """Counters and timers that a checkpoint restores (all derivable state is recomputed)."""

    frames: int = 0
    updates: int = 0
    critic_updates: int = 0
    actor_updates: int = 0
    adversary_updates: int = 0
    update_carry: float = 0.0
    train_time: float = 0.0
    collect_time: float = 0.0
    update_time: float = 0.0
    learn_frames: int = 0
    learn_time: float = 0.0
    best_eval: float = -math.inf
    last_eval: float | None = None
    last_eval_std: float | None = None
    last_eval_adversary: float | None = None
    last_calibration: dict[str, float] | None = None
    last_attack_drop: dict[str, float] | None = None
    # the final evaluation's metrics, once logged and checkpointed: a rerun after a kill between
    # the final checkpoint and result.json writes result.json without evaluating (or saving) again
    final_metrics: dict[str, float] | None = None
    next_eval: int = 0
    next_log: int = 0
    next_checkpoint: int = 0
    recent_returns: list[float] = field(default_factory=list)


def training_alpha(cfg: Config, frames: int) -> float:
    """The α the env and losses use at ``frames`` (0 for DDPG; the curriculum if enabled)."""
    schedule = make_algorithm(cfg.algo).alpha_schedule(cfg.alpha)
    schedule.set_frames(frames)
    return schedule.value


def eval_seeds(cfg: Config) -> list[int]:
    """A run's evaluation env seeds: the same at every evaluation, for nominal and attacked episodes."""
    return [cfg.seed + 1_000_003 + e for e in range(cfg.train.eval_episodes)]


def evaluate_run(cfg: Config, state: RunState, eval_env, agent) -> dict[str, float]:
    """Nominal episodes, the critic's calibration on them, and the paired vertex attack at ``cfg.alpha``.

    ``eval/q_bias`` (and ``_ratio``) compares the critic's ``Q(s, π(s))`` on the nominal
    episodes' states with their realised discounted return in the update's reward units
    (see :func:`~torchrl_robust.trainers.evaluation.critic_calibration`);
    ``eval/attack_drop`` is the nominal minus the attacked return over the same seeds.
    ``state``'s last-evaluation fields are updated; ``agent`` is one seed's (its ``attack``
    searches its own critic).
    """
    s = state
    seeds = eval_seeds(cfg)
    nominal = run_episodes(eval_env, agent.actor, episodes=len(seeds), seeds=seeds, critic=agent.critic)
    returns = [e.ret for e in nominal]
    metrics = {"eval/return": float(np.mean(returns)), "eval/return_std": float(np.std(returns))}
    metrics["eval/episode_length"] = float(np.mean([e.length for e in nominal]))
    calibration = critic_calibration(nominal, gamma=cfg.optim.gamma, reward_scale=cfg.env.reward_scale)
    metrics.update({f"eval/{k}": float(v) for k, v in calibration.items() if k != "states"})
    s.last_eval, s.last_eval_std = metrics["eval/return"], metrics["eval/return_std"]
    s.last_calibration = {k: float(v) for k, v in calibration.items()}
    s.best_eval = max(s.best_eval, metrics["eval/return"])
    if cfg.train.eval_adversary and cfg.alpha > 0:
        agent.attack.alpha = cfg.alpha
        attacked = run_episodes(
            eval_env, agent.actor, episodes=len(seeds), seeds=seeds, alpha=cfg.alpha, adversary=agent.attack
        )
        metrics["eval/return_vertex_adversary"] = float(np.mean([e.ret for e in attacked]))
        drop = attack_drop(nominal, attacked)
        metrics.update({f"eval/{k}": float(v) for k, v in drop.items() if k != "episodes"})
        s.last_eval_adversary = metrics["eval/return_vertex_adversary"]
        s.last_attack_drop = {k: float(v) for k, v in drop.items()}
    return metrics


def run_result(
    cfg: Config,
    state: RunState,
    status: str,
    *,
    run_info: dict[str, Any],
    attack_search: str,
    sec_per_1k_steps: float,
    wall_time_s: float,
    started_at: float,
    resumed: dict[str, Any] | None,
    device: torch.device,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A run's ``result.json`` content, from its config and counters (one layout for every trainer)."""
    s = state
    calibration, drop = s.last_calibration, s.last_attack_drop
    return {
        "status": status,
        "algo": cfg.algo.name,
        "env": cfg.env.name,
        "alpha": cfg.alpha,
        "seed": cfg.seed,
        **run_info,
        "frames": s.frames,
        "total_frames": cfg.train.total_frames,
        "updates": {"critic": s.critic_updates, "actor": s.actor_updates, "adversary": s.adversary_updates},
        "final_eval_return": s.last_eval,
        "final_eval_return_std": s.last_eval_std,
        "eval_episodes": cfg.train.eval_episodes,
        "final_eval_return_vertex_adversary": s.last_eval_adversary,
        # the critic's calibration and the attack's realised strength at the final evaluation
        "final_q_bias": None if calibration is None else calibration["q_bias"],
        "final_q_bias_ratio": None if calibration is None else calibration["q_bias_ratio"],
        "final_q_mean": None if calibration is None else calibration["q_mean"],
        "final_mc_return": None if calibration is None else calibration["mc_return"],
        "final_attack_drop": None if drop is None else drop["attack_drop"],
        "final_attack_drop_ci": None
        if drop is None
        else [drop["attack_drop_ci_low"], drop["attack_drop_ci_high"]],
        "attack_search": attack_search,
        "best_eval_return": None if s.best_eval == -math.inf else s.best_eval,
        "wall_time_s": wall_time_s,  # this invocation (a resume restarts it)
        "train_time_s": s.train_time,
        "collect_time_s": s.collect_time,
        "update_time_s": s.update_time,
        "sec_per_1k_steps": sec_per_1k_steps,
        "resumed": resumed,
        "started_at": started_at,
        "finished_at": time.time(),
        "device": str(device),
        "threads": torch.get_num_threads(),
        **(extra or {}),
    }


def compiled(fn, mode: str):
    """``fn`` itself for ``compile=none``, else ``torch.compile(fn)`` in that mode (``default``: torch's)."""
    return fn if mode == "none" else torch.compile(fn, mode=None if mode == "default" else mode)


@torch.no_grad()
def vertex_gaps(agent, sample: TensorDictBase) -> torch.Tensor:
    """``Q(s, π(s)) - min_v Q(s, mix(π(s), v))`` per sampled state, with the agent's test-time attack."""
    td = sample.select(*agent.actor.in_keys).clone()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = agent.actor(td)
        nominal = agent.critic(td.clone())["state_action_value"]
        adversary = agent.attack(td.clone())["adversary_action"]
        td.set("action", mix_actions(td["action"], adversary, agent.attack.alpha))
        attacked = agent.critic(td)["state_action_value"]
    return nominal - attacked


def check_same_config(saved_path: Path, current: dict[str, Any]) -> None:
    """Refuses to resume a folder whose saved ``config.yaml`` differs from ``current`` (by meaning).

    Raises:
        ValueError: naming the differing keys.
    """
    if not saved_path.exists():
        return
    try:
        # through the schema, so that a config saved before a schema change compares by meaning
        saved = config_to_dict(to_config(OmegaConf.load(saved_path)))
    except Exception as err:  # a YAML, OmegaConf or schema error: the file cannot say what the run was
        raise ValueError(
            f"{saved_path} cannot be read ({type(err).__name__}: {str(err).splitlines()[0]}): torn by a kill "
            "while written in place (torchrl_robust before 2026-12-22), or edited by hand. If the command "
            "line is the run's own, delete it and rerun: the resume rewrites it; otherwise pick another "
            "hydra.run.dir."
        ) from err
    diffs = config_differences(saved, current)
    if diffs:
        raise ValueError(
            f"{saved_path.parent} holds a checkpoint of a run with another config ({'; '.join(diffs)}): "
            "resuming would mix two experiments; pick another hydra.run.dir."
        )


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 - the global RNG other libraries draw from
    torch.manual_seed(seed)


def _strict_json(value: Any) -> Any:
    """NaN and infinities as ``null``: strict JSON parsers (JavaScript, ``jq``, Go) reject them."""
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    text = json.dumps(_strict_json(json.loads(json.dumps(payload, default=float))), indent=2, allow_nan=False)
    write_text_atomic(path, text)


def _interrupted_during_final_evaluation(stop: _StopFlag, status: str) -> str:
    """A signal that arrived during the final evaluation still ends the run with code 130.

    The final checkpoint (with the final metrics) is written by then: the rerun writes
    ``result.json`` from it without evaluating again.
    """
    if stop.signum is None:
        return status
    log.warning("interrupted during the final evaluation: final checkpoint written; rerun to finish")
    return "interrupted"


class _StopFlag:
    """SIGINT/SIGTERM set a flag; the loop checkpoints at the next batch and stops."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _StopFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread (e.g. some launchers): no handler
                pass
        return self

    def _handle(self, signum, frame) -> None:
        self.signum = signum

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class Trainer:
    """One run's envs, networks, losses, buffer and counters; :func:`train` drives it.

    ``self.algorithm`` says what differs between algorithms; ``self.alpha`` is the one
    owner of the training α, read by the training env's ``ActionMixTransform``, the
    losses and the training adversary, and stepped once per collected batch.
    """

    def __init__(self, cfg: Config, run_dir: Path) -> None:
        self.cfg, self.run_dir = cfg, run_dir
        self.device = resolve_device(cfg.device)
        if cfg.threads > 0:
            torch.set_num_threads(cfg.threads)
        _seed_everything(cfg.seed)
        self.algorithm = make_algorithm(cfg.algo)
        self.alpha = self.algorithm.alpha_schedule(cfg.alpha)
        self.env = self.make_training_env()
        self.env.set_seed(cfg.seed)
        # evaluation sets its own α per episode batch (0 nominal, the attack's under attack)
        self.eval_env = make_env(cfg.env, 0.0, obs_norm=observation_norm(self.env))
        self.eval_env.set_seed(cfg.seed + 1_000_003)
        self.agent = make_agent(cfg, self.env, self.device, algorithm=self.algorithm, alpha=self.alpha)
        self.loss, self.adversary_loss = make_losses(cfg, self.agent, self.alpha, self.algorithm)
        # what the collector runs after the actor (EAR-SAC: the search on the loss's live twins)
        self.agent.adversary = self.algorithm.collection_adversary(self.agent.adversary, self.loss)
        self.target_updater = ForeachSoftUpdate(self.loss, tau=cfg.optim.tau)
        self.optimisers = make_optimisers(cfg, self.agent, self.algorithm, loss=self.loss)
        # stepped with the actor (SAC's temperature)
        self.extra_optimisers = list(self.algorithm.extra_optimisers(self.loss))
        self.buffer = make_replay_buffer(cfg)
        self.schedule = self.algorithm.update_schedule()
        self.checkpoints = CheckpointManager(run_dir / "checkpoints")
        self.state = RunState(next_eval=cfg.train.eval_every, next_checkpoint=cfg.train.checkpoint_every)
        self.log_acc: dict[str, list[float]] = {}
        self.last_sample: TensorDictBase | None = None
        # compiled: one graph per (update_actor, update_adversary) pattern the schedule uses;
        # "reduce-overhead" replays it as a CUDA graph on CUDA (plain compile on CPU)
        self._compute_losses = compiled(self._losses, cfg.compile)

    def make_training_env(self, num_envs: int = 0):
        """The NR-MDP env the collector steps: mixes with ``self.alpha``, adds the mixed-action noise."""
        return make_env(
            self.cfg.env,
            self.alpha,
            noise_std=self._mixed_noise(),
            track_init=self.cfg.exploration.noise == Noise.ou,
            num_envs=num_envs,
        )

    def _mixed_noise(self) -> float:
        exp = self.cfg.exploration
        if not self.algorithm.additive_exploration:  # SAC: the policy's own sampling
            return 0.0
        return exp.sigma if exp.target == NoiseTarget.mixed else 0.0

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything a checkpoint holds (the replay buffer is saved beside it)."""
        norm = observation_norm(self.env)
        return {
            "run_state": self.state.__dict__.copy(),
            "actor": self.agent.actor.state_dict(),
            "critic": self.agent.critic.state_dict(),
            "adversary": None if self.agent.adversary is None else self.agent.adversary.state_dict(),
            "loss": self.loss.state_dict(),
            "optimisers": {k: o.state_dict() for k, o in self.optimisers.items()},
            "obs_norm": None if norm is None else norm.state_dict(),
            "rng": get_rng_state(),
            "config": config_to_dict(self.cfg),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores a :meth:`state_dict`; the env starts a new episode."""
        self.state = RunState(**state["run_state"])
        self.agent.actor.load_state_dict(state["actor"])
        self.agent.critic.load_state_dict(state["critic"])
        if self.agent.adversary is not None:
            self.agent.adversary.load_state_dict(state["adversary"])
        self.loss.load_state_dict(state["loss"])
        for key, opt in self.optimisers.items():
            opt.load_state_dict(state["optimisers"][key])
        for env in (self.env, self.eval_env):
            norm = observation_norm(env)
            if norm is not None and state["obs_norm"] is not None:
                norm.load_state_dict(state["obs_norm"])
        set_rng_state(state["rng"])
        # a resumed run starts new episodes: reseed so it does not replay the first ones
        self.env.set_seed(self.cfg.seed + self.state.frames)
        self.alpha.set_frames(self.state.frames)  # the curriculum's α at this frame

    def latest_checkpoint(self) -> Path | None:
        """The newest checkpoint folder, if any."""
        return self.checkpoints.latest_path

    def save_checkpoint(self) -> Path:
        """Writes an atomic checkpoint with the replay buffer; returns its folder."""
        return self.checkpoints.save(self.state_dict(), self.state.frames, self.buffer)

    # ------------------------------------------------------------------ update
    def _losses(
        self, sample: TensorDictBase, update_actor: bool, update_adversary: bool
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The summed loss of the players updated at this step, and its detached parts."""
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            loss_value, meta = self.loss.loss_value(sample)
            total = loss_value
            out = {"loss_value": loss_value.detach(), "q_pred": meta["pred_value"].detach().mean()}
            if update_actor:
                loss_actor, actor_meta = self.loss.loss_actor(sample)
                total = total + loss_actor
                out["loss_actor"] = loss_actor.detach()
                for name, extra in self.algorithm.extra_losses(self.loss, actor_meta).items():
                    total = total + extra
                    out[f"loss_{name}"] = extra.detach()
                for name, value in self.algorithm.extra_metrics(self.loss, actor_meta).items():
                    out[name] = value.detach().mean()
            if update_adversary:
                loss_adversary, _ = self.adversary_loss.adversary_loss(sample)
                total = total + loss_adversary
                out["loss_adversary"] = loss_adversary.detach()
        return total, out

    def update(self, sample: TensorDictBase) -> dict[str, torch.Tensor]:
        """One gradient step: critic always, players as the schedule says."""
        if self.cfg.env.reward_scale != 1.0:
            sample.set(("next", "reward"), sample.get(("next", "reward")) * self.cfg.env.reward_scale)
        step = self.state.updates
        update_actor, update_adversary = self.schedule.players(step)
        for opt in self.optimisers.values():
            opt.zero_grad(set_to_none=True)
        total, out = self._compute_losses(sample, update_actor, update_adversary)
        if not torch.isfinite(total):
            # before any optimiser step: one Adam step on a NaN gradient makes every weight NaN
            parts = {k: v.tolist() for k, v in out.items()}  # a number, or one per seed
            latest = self.latest_checkpoint()
            raise FloatingPointError(
                f"non-finite loss at update {self.state.updates} (frame {self.state.frames}): {parts}. "
                "The run stops before the optimiser step; its last good checkpoint "
                f"({latest if latest is not None else 'none yet'}) is kept. Look for NaN/inf rewards "
                "or observations in the env (a reward of NaN gives loss_value=nan)."
            )
        total.backward()
        self.optimisers["critic"].step()
        self.state.critic_updates += 1
        if update_actor:
            self.optimisers["actor"].step()
            for name in self.extra_optimisers:
                self.optimisers[name].step()
            self.state.actor_updates += 1
        if update_adversary:
            self.optimisers["adversary"].step()
            self.state.adversary_updates += 1
        if self.schedule.update_targets(step):  # TD3: on the delayed actor steps only
            self.target_updater.step()
        self.state.updates += 1
        return out

    def vertex_q_gap(self, sample: TensorDictBase) -> float:
        """Mean ``Q(s, π(s)) - min_v Q(s, mix(π(s), v))`` at the configured α: what the attack costs."""
        return vertex_gaps(self.agent, sample).mean().item()

    # ------------------------------------------------------------------ evaluation
    def eval_seeds(self) -> list[int]:
        """The evaluation episodes' env seeds: the same at every evaluation, and for nominal and attacked."""
        return eval_seeds(self.cfg)

    def run_evaluation(self) -> dict[str, float]:
        """Nominal episodes, the critic's calibration, the paired vertex attack (:func:`evaluate_run`)."""
        return evaluate_run(self.cfg, self.state, self.eval_env, self.agent)

    # ------------------------------------------------------------------ loop
    def timing(self) -> dict[str, float]:
        """Seconds per 1,000 learning steps, frames per second, collection/update split."""
        s = self.state
        per_1k = 1000.0 * s.learn_time / s.learn_frames if s.learn_frames else float("nan")
        return {
            "time/sec_per_1k_steps": per_1k,
            "time/fps": s.frames / s.train_time if s.train_time else float("nan"),
            "time/collect_s": s.collect_time,
            "time/update_s": s.update_time,
        }

    def step(self, data: TensorDictBase, collector, waited_since: float) -> bool:
        """Stores one collected batch and runs the updates it pays for; returns whether it learned.

        ``waited_since`` is when the loop started waiting for ``data`` (``time.perf_counter()``):
        the time up to now counts as collection, the rest of this call as update time. The
        update phase is timed with TorchRL's ``timeit`` (CUDA-synchronised on a GPU, so
        asynchronous kernels are not booked as collection), which also makes it show in
        ``torchrl.timeit.print()``.
        """
        s = self.state
        collect_s = time.perf_counter() - waited_since
        with timeit("torchrl_robust/update", sync=self.device.type == "cuda") as update_timer:
            learning = self._store_and_learn(data, collector)
            update_s = update_timer.elapsed()
        s.collect_time += collect_s
        s.update_time += update_s
        s.train_time += collect_s + update_s
        if learning:
            s.learn_frames += self.frames_of(data)
            s.learn_time += collect_s + update_s
        return learning

    def frames_of(self, data: TensorDictBase) -> int:
        """The frames one run collected in ``data`` (a seed-stacked job's batch holds every seed's)."""
        return data.numel()

    def progress(self, metrics: dict[str, float], key: str) -> float | None:
        """The progress bar's number for ``key`` (a seed-stacked job shows the mean over its seeds)."""
        return metrics.get(key)

    def store(self, data: TensorDictBase) -> None:
        """Writes a collected batch into the replay buffer and keeps the last 10 episode returns."""
        s = self.state
        self.buffer.extend(data.reshape(-1))
        done = data["next", "done"].squeeze(-1)
        if done.any():
            s.recent_returns.extend(data["next", "episode_reward"][done].squeeze(-1).tolist())
            s.recent_returns = s.recent_returns[-10:]

    def _store_and_learn(self, data: TensorDictBase, collector) -> bool:
        cfg, s = self.cfg, self.state
        batch_frames = self.frames_of(data)
        s.frames += batch_frames
        self.store(data)
        learning = s.frames > cfg.train.init_random_frames and len(self.buffer) >= cfg.optim.batch_size
        if learning:
            s.update_carry += cfg.train.utd_ratio * batch_frames
            n_updates, s.update_carry = int(s.update_carry), s.update_carry - int(s.update_carry)
            for _ in range(n_updates):
                self.last_sample = sample_batch(self.buffer).to(self.device)
                for k, v in self.update(self.last_sample).items():
                    # a number, or one per seed for a seed-stacked job
                    self.log_acc.setdefault(k, []).append(v.tolist())
            collector.update_policy_weights_()
        self.alpha.step(batch_frames)  # env, losses and adversary read it
        return learning

    def train_metrics(self) -> dict[str, float]:
        """Averages of the update metrics since the last call, returns, α, counters, timing."""
        s = self.state
        metrics = {f"train/{k}": float(np.mean(v)) for k, v in self.log_acc.items()}
        self.log_acc.clear()
        if s.recent_returns:
            metrics["train/episode_return"] = float(np.mean(s.recent_returns))
        if self.last_sample is not None:
            metrics["train/vertex_q_gap"] = self.vertex_q_gap(self.last_sample)
        metrics["train/alpha"] = self.alpha.value
        metrics["train/updates"] = s.updates
        metrics.update(self.timing())
        return metrics

    def make_collector(self):
        """The exploration policy's collector for the frames still to collect."""
        policy = make_exploration_policy(self.cfg, self.agent, self.algorithm)
        return make_collector(self.cfg, self.env, policy, frames_done=self.state.frames, device=self.device)

    def run(self, logger: MetricsLogger, stop: _StopFlag) -> str:
        """Collects and learns until ``train.total_frames``; returns the status."""
        cfg, s = self.cfg, self.state
        if s.frames >= cfg.train.total_frames:
            return "complete"  # resumed from the final checkpoint: nothing left to collect
        collector = self.make_collector()
        pbar = progress_bar(cfg, s.frames)
        clock = LearningClock(cfg, s.frames)
        postfix: dict[str, float] = {}
        status = "complete"
        tick = time.perf_counter()
        try:
            for data in collector:
                self.step(data, collector, tick)
                was_learning = clock.learning
                clock.update(s.frames)
                if clock.learning and not was_learning:
                    start_learning_bar(pbar)
                pbar.update(self.frames_of(data))
                if s.frames >= s.next_log or s.frames >= cfg.train.total_frames:
                    s.next_log = s.frames + cfg.train.log_every
                    metrics = self.train_metrics()
                    if (value := self.progress(metrics, "train/episode_return")) is not None:
                        postfix["train_return"] = round(value, 1)
                    logger.log(s.frames, metrics)
                # the final evaluation happens after the loop, once
                if cfg.train.eval_every and s.next_eval <= s.frames < cfg.train.total_frames:
                    s.next_eval += cfg.train.eval_every
                    metrics = self.run_evaluation()
                    postfix["eval_return"] = round(self.progress(metrics, "eval/return"), 1)
                    logger.log(s.frames, metrics)
                pbar.set_postfix(postfix, refresh=False)
                if s.frames >= s.next_checkpoint and s.frames < cfg.train.total_frames:
                    s.next_checkpoint += cfg.train.checkpoint_every
                    self.save_checkpoint()
                if stop.signum is not None:
                    status = "interrupted"
                    break
                tick = time.perf_counter()
        finally:
            collector.shutdown()
            pbar.close()
        return status


def train(cfg: DictConfig | Config, run_dir: str | os.PathLike) -> dict[str, Any]:
    """Trains one run in ``run_dir`` and returns its ``result.json`` content.

    Everything lands in ``run_dir``: ``config.yaml``, ``metrics.csv`` (and the
    wandb run), ``checkpoints/`` and ``result.json``. With ``cfg.resume`` (the
    default) a run directory holding a checkpoint continues from it and ends at
    the same total frame count; one holding a complete ``result.json`` is not
    trained again. SIGINT/SIGTERM write a checkpoint before returning with
    ``status == "interrupted"``. ``run_dir`` is locked (:class:`RunLock`) while this
    runs: a second launch on it raises ``RunLockedError`` naming the first.
    """
    with RunLock(run_dir):
        return _train(cfg, run_dir)


def _train(cfg: DictConfig | Config, run_dir: str | os.PathLike) -> dict[str, Any]:
    cfg = to_config(cfg)
    validate_config(cfg)
    if cfg.seeds is not None:
        raise ValueError(
            f"seeds={list(cfg.seeds)} trains several seeds in one job: call "
            "torchrl_robust.trainers.train_seeds(cfg, job_dir) (run.py does), or set seed=<s> and seeds=null."
        )
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    result_path = run_dir / "result.json"
    # a torn result.json warns and counts as missing: it is rebuilt from the final checkpoint below
    if (previous := read_result(run_dir)) is not None:
        if previous.get("status") == "complete":
            if not cfg.resume:
                raise FileExistsError(
                    f"{run_dir} already holds a complete run (result.json) and resume=false: pick "
                    "another hydra.run.dir rather than overwrite it."
                )
            return previous
    checkpoints = CheckpointManager(run_dir / "checkpoints")
    if not cfg.resume and checkpoints.latest_path is not None:
        raise FileExistsError(
            f"{run_dir} holds checkpoints and resume=false: pick another hydra.run.dir, or resume=true."
        )
    current = config_to_dict(cfg)
    saved_path = run_dir / "config.yaml"
    if cfg.resume and checkpoints.latest_path is not None:
        check_same_config(saved_path, current)
    save_yaml_atomic(current, saved_path)  # a kill mid-write must not tear what the resume compares
    started, started_at = time.perf_counter(), time.time()
    trainer = Trainer(cfg, run_dir)
    resumed = None
    loaded = checkpoints.load(trainer.buffer) if cfg.resume else None
    if loaded is not None:
        trainer.load_state_dict(loaded[0])
        resumed = {
            "frame": trainer.state.frames,
            "updates": trainer.state.updates,
            "buffer_size": len(trainer.buffer),
            "checkpoint": loaded[1].name,
        }
    announce_start(cfg, run_dir, trainer.algorithm.label, resumed)
    resumed_from = None if resumed is None else resumed["frame"]
    logger = MetricsLogger(
        run_dir,
        cfg.logger.backend,
        config=current,
        project=cfg.logger.project,
        mode=cfg.logger.mode,
        resume_step=resumed_from or 0,  # rows past the restart point (or all, without a checkpoint) go
        name=f"{cfg.algo.name}-{cfg.env.name}-a{cfg.alpha}-s{cfg.seed}",
        **wandb_grouping(cfg),
    )
    try:
        with _StopFlag() as stop:
            status = trainer.run(logger, stop)
            if status != "complete":
                trainer.save_checkpoint()
            elif trainer.state.final_metrics is None:
                trainer.state.final_metrics = trainer.run_evaluation()
                logger.log(trainer.state.frames, trainer.state.final_metrics)
                trainer.save_checkpoint()
                status = _interrupted_during_final_evaluation(stop, status)
    finally:
        logger.close()
    result = run_result(
        cfg,
        trainer.state,
        status,
        run_info=trainer.algorithm.run_info(trainer.agent.adversary),
        attack_search=trainer.agent.attack.resolved_search,
        sec_per_1k_steps=trainer.timing()["time/sec_per_1k_steps"],
        wall_time_s=time.perf_counter() - started,
        started_at=started_at,
        resumed=resumed,
        device=trainer.device,
    )
    if status == "complete":
        _write_json(result_path, result)
    return result
