"""Seed-vectorised training: ``S`` seeds of one configuration in one process (``seeds=[0,1,...]``).

What is stacked, and why it equals ``S`` single runs:

- **Envs**: one in-process ``SyncVectorEnv`` of ``S`` copies; copy ``i`` is seeded with seed
  ``i`` as a single run seeds its env.
- **Networks**: seed ``i``'s actor, critic and adversary are built exactly as a single run with
  that seed builds them (same RNG draws), then stacked
  (:func:`~torchrl_robust.modules.ensemble.stack_modules`: batched matrix products, seed dimension
  first). TD3's second critic and every target copy are taken from seed ``i``'s single-seed loss, so
  they start where a single run's do.
- **Replay**: one storage with a seed dimension, ``batch_size`` rows drawn independently per
  seed (:mod:`~torchrl_robust.trainers.seed_buffer`).
- **Update**: the same TorchRL losses on ``[S, B]`` batches with ``reduction="none"``; each
  seed's loss is its own batch mean, and the total is their **sum**, so seed ``i``'s
  gradient is exactly its single-run gradient (parameters of one seed never touch another's
  outputs). Adam, weight decay and the soft target update are elementwise, so one optimiser
  step over the stack is ``S`` independent steps (``tests/test_seed_stack.py`` checks one
  stacked update against ``S`` single updates to 1e-5).

Each seed writes the run folder a single run with ``seed=s`` would write, ``<job>/seed-<s>/``:
``config.yaml`` (``seed=s``), ``metrics.csv``, ``result.json`` and single-seed checkpoints
(its own slice of the networks, losses, optimiser states and replay buffer, in the single-run
layout), so evaluation, the record and the report read them unchanged. A job resumes by
loading its ``S`` seeds' checkpoints and stacking them again.

Those checkpoints are ``S`` saves, one after another, not one atomic step, so a job resumes
from the newest frame at which **every** seed has a valid checkpoint (a kill between two
seeds' saves, or one seed's damaged checkpoint, costs at most one checkpoint interval), and a
seed prunes its older checkpoints only once every seed has written the new one: until then
each seed keeps the previous common frame.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictParams
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_robust._files import save_yaml_atomic
from torchrl_robust.algorithms import make_algorithm
from torchrl_robust.config import (
    Config,
    config_to_dict,
    to_config,
    validate_config,
)
from torchrl_robust.modules.ensemble import StackedMLP, stack_modules, unstack_module
from torchrl_robust.modules.vertex_adversary import VertexAdversaryModule
from torchrl_robust.objectives import ForeachSoftUpdate
from torchrl_robust.trainers.checkpoint import (
    BUFFER_FILE,
    STATE_FILE,
    CheckpointError,
    CheckpointManager,
    CheckpointWarning,
    checkpoint_frames,
    get_rng_state,
    read_result,
    set_rng_state,
)
from torchrl_robust.trainers.factories import (
    Agent,
    make_agent,
    make_collector,
    make_env,
    make_exploration_policy,
    make_losses,
    make_optimisers,
    resolve_device,
)
from torchrl_robust.trainers.lock import RunLock
from torchrl_robust.trainers.messages import announce_start
from torchrl_robust.trainers.metrics import MetricsLogger, wandb_grouping
from torchrl_robust.trainers.seed_buffer import make_seed_replay_buffer, single_seed_buffer
from torchrl_robust.trainers.trainer import (
    RunState,
    Trainer,
    _interrupted_during_final_evaluation,
    _seed_everything,
    _StopFlag,
    _write_json,
    check_same_config,
    compiled,
    evaluate_run,
    run_result,
    vertex_gaps,
)

__all__ = ["SeedStackTrainer", "seed_config", "seed_run_dir", "train_seeds"]

# RunState fields that differ between the seeds of a job; the others (counters, timers) are shared
_PER_SEED_FIELDS = (
    "best_eval",
    "last_eval",
    "last_eval_std",
    "last_eval_adversary",
    "last_calibration",
    "last_attack_drop",
    "final_metrics",
    "recent_returns",
)


def seed_config(cfg: Config, seed: int) -> Config:
    """Seed ``seed``'s config: the job's with ``seed=seed`` and no ``seeds`` (what a single run saves)."""
    single = to_config(config_to_dict(cfg))
    single.seed, single.seeds = int(seed), None
    return single


def seed_run_dir(job_dir: str | Path, seed: int) -> Path:
    """Seed ``seed``'s run folder inside a seed-stacked job's folder."""
    return Path(job_dir) / f"seed-{seed}"


def _per_seed(x: torch.Tensor, num_seeds: int) -> torch.Tensor:
    """Mean over everything but the seed dimension of a ``[..., S, B]`` loss or value: ``[S]``."""
    if x.ndim < 2 or x.shape[-2] != num_seeds:
        raise ValueError(f"expected a [..., {num_seeds}, batch] tensor, got shape {list(x.shape)}.")
    return x.movedim(-2, 0).reshape(num_seeds, -1).mean(-1)


def _valid_by_frame(folders: list[list[Path]], rejected: list[dict[Path, str]]) -> list[dict[int, Path]]:
    """Per seed: frame -> the newest of its folders at that frame that is not rejected."""
    out = []
    for fs, bad in zip(folders, rejected, strict=True):
        by_frame: dict[int, Path] = {}
        for path in fs:  # newest first: a later revision at one frame wins
            if path not in bad:
                by_frame.setdefault(checkpoint_frames(path), path)
        out.append(by_frame)
    return out


def _common_frames(valid: list[dict[int, Path]]) -> list[int]:
    """The frames every seed has a valid checkpoint at, newest first."""
    return sorted(set(valid[0]).intersection(*valid[1:]), reverse=True)


def _per_seed_moment(name: str, value: Any) -> bool:
    """Whether an optimiser state entry is per parameter entry (Adam's moments), not shared (its step)."""
    return torch.is_tensor(value) and name != "step"


def _single_key(key: str) -> str:
    # a StackedMLP's layers sit under "layers.<i>", the member MLP's under "<i>"
    return key.replace(".layers.", ".")


class _SeedSlicer:
    """Cuts a stacked state dict (networks, losses, optimisers) into single-seed ones and back.

    A tensor of a :class:`StackedMLP` has its seed dimension at ``d``: 0 in a network, and in a
    TorchRL loss after the dimensions the loss prepends (TD3's twin critics: ``d = 1``), which
    is the batch size of the loss's ``TensorDictParams``. Everything else (spec bounds, γ) is
    shared by the seeds and copied as is.
    """

    @staticmethod
    def _module_dims(state: dict[str, torch.Tensor]) -> dict[str, int | None]:
        return {k: (0 if ".layers." in k or k.startswith("layers.") else None) for k in state}

    @staticmethod
    def loss_dims(loss: torch.nn.Module) -> dict[str, int | None]:
        """The seed dimension of every entry of ``loss.state_dict()`` (``None``: shared)."""
        dims: dict[str, int | None] = {}
        for key in loss.state_dict():
            # _modules, not getattr: TorchRL's LossModule.__getattr__ warns on a read of target_*_params
            # before a target updater holds them, and this runs before the trainer attaches one
            owner = loss._modules.get(key.split(".", 1)[0])
            batch = owner.batch_dims if isinstance(owner, TensorDictParams) else 0
            dims[key] = batch if ".layers." in key else None
        # entries of the loss's own with a leading seed dimension (SAC's per-seed temperature)
        for key in getattr(loss, "seed_state_keys", ()):
            dims[key] = 0
        return dims

    @staticmethod
    def param_dims(loss: torch.nn.Module) -> dict[int, int]:
        """``id(parameter) -> seed dimension`` for parameters a loss holds with prepended dimensions."""
        dims: dict[int, int] = {}
        for value in loss.__dict__.get("_modules", {}).values():
            if isinstance(value, TensorDictParams):
                for p in value.values(True, True):
                    dims[id(p)] = value.batch_dims
        return dims

    def cut(self, state: dict[str, Any], index: int, dims: dict[str, int | None] | None = None) -> dict:
        """Seed ``index``'s single-seed state dict of a stacked module or loss state dict."""
        dims = dims if dims is not None else self._module_dims(state)
        out = {}
        for key, value in state.items():
            d = dims.get(key)
            out[_single_key(key)] = value if d is None else value.select(d, index).clone()
        return out

    def join(self, singles: list[dict[str, Any]], stacked: dict[str, Any], dims=None) -> dict:
        """A stacked state dict (keys and layout of ``stacked``) from ``S`` single-seed ones."""
        dims = dims if dims is not None else self._module_dims(stacked)
        out = {}
        for key in stacked:
            d, single_key = dims.get(key), _single_key(key)
            out[key] = (
                singles[0][single_key] if d is None else torch.stack([s[single_key] for s in singles], d)
            )
        return out

    def cut_optimiser(self, opt: torch.optim.Optimizer, index: int, dims: dict[int, int]) -> dict:
        """Seed ``index``'s slice of an optimiser's state (per-parameter moments; shared step counts)."""
        state = opt.state_dict()
        params = [p for group in opt.param_groups for p in group["params"]]
        out = {}
        for i, per_param in state["state"].items():
            d = dims.get(id(params[i]), 0)
            out[i] = {
                k: v.select(d, index).clone() if _per_seed_moment(k, v) else v for k, v in per_param.items()
            }
        return {"state": out, "param_groups": state["param_groups"]}

    def join_optimiser(self, opt: torch.optim.Optimizer, singles: list[dict], dims: dict[int, int]) -> dict:
        """The stacked optimiser state of ``S`` single-seed ones (``opt``'s parameter order)."""
        params = [p for group in opt.param_groups for p in group["params"]]
        out = {}
        for i in singles[0]["state"]:
            d = dims.get(id(params[i]), 0)
            # moments are stacked (a scalar parameter's are 0-d); the step count is every seed's
            out[i] = {
                k: torch.stack([s["state"][i][k] for s in singles], d) if _per_seed_moment(k, v) else v
                for k, v in singles[0]["state"][i].items()
            }
        return {"state": out, "param_groups": singles[0]["param_groups"]}


class SeedStackTrainer(Trainer):
    """``S`` seeds of one configuration trained together; ``self.seeds`` names them.

    The job-level ``self.state`` holds the counters and timers every seed shares (frames per
    seed, updates); ``self.seed_states[i]`` holds seed ``i``'s evaluations and returns.
    """

    def __init__(self, cfg: Config, job_dir: Path) -> None:
        self.cfg, self.run_dir = cfg, job_dir
        self.seeds = [int(s) for s in cfg.seeds]
        self.num_seeds = S = len(self.seeds)
        self.seed_cfgs = [seed_config(cfg, s) for s in self.seeds]
        self.seed_dirs = [seed_run_dir(job_dir, s) for s in self.seeds]
        self.device = resolve_device(cfg.device)
        if cfg.threads > 0:
            torch.set_num_threads(cfg.threads)
        self.algorithm = make_algorithm(cfg.algo)
        self.alpha = self.algorithm.alpha_schedule(cfg.alpha)
        self.env = self.make_training_env(num_envs=S)
        self.eval_env = make_env(cfg.env, 0.0)
        self.eval_env.set_seed(self.seeds[0] + 1_000_003)
        singles = []
        for seed_cfg in self.seed_cfgs:
            # each seed's networks and losses as its single run builds them (same RNG draws)
            _seed_everything(seed_cfg.seed)
            agent = make_agent(
                seed_cfg, self.eval_env, self.device, algorithm=self.algorithm, alpha=self.alpha
            )
            singles.append((agent, *make_losses(seed_cfg, agent, self.alpha, self.algorithm)))
        self._seed_envs(self.seeds)
        self.agent = self._stack_agent([a for a, _, _ in singles])
        self.loss, self.adversary_loss = make_losses(cfg, self.agent, self.alpha, self.algorithm)
        self.agent.adversary = self.algorithm.collection_adversary(self.agent.adversary, self.loss)
        self.slicer = _SeedSlicer()
        for loss, index in ((self.loss, 1), (self.adversary_loss, 2)):
            if loss is None:
                continue
            loss.reduction = "none"  # per-seed means, summed in _losses
            dims = self.slicer.loss_dims(loss)
            loss.load_state_dict(
                self.slicer.join([x[index].state_dict() for x in singles], loss.state_dict(), dims)
            )
        self.target_updater = ForeachSoftUpdate(self.loss, tau=cfg.optim.tau)
        self.optimisers = make_optimisers(cfg, self.agent, self.algorithm, loss=self.loss)
        self.extra_optimisers = list(self.algorithm.extra_optimisers(self.loss))
        self.buffer = make_seed_replay_buffer(S, cfg.optim.buffer_size, cfg.optim.batch_size)
        self.schedule = self.algorithm.update_schedule()
        self.checkpoints = [CheckpointManager(d / "checkpoints") for d in self.seed_dirs]
        self.state = RunState(next_eval=cfg.train.eval_every, next_checkpoint=cfg.train.checkpoint_every)
        self.seed_states = [RunState() for _ in self.seeds]
        # the job's checkpoints written by every seed, newest first, one path per seed: what the
        # seeds keep on disk (a seed's own newest checkpoint may not be one of them yet)
        self.committed: list[list[Path]] = []
        self.log_acc: dict[str, list[list[float]]] = {}
        self.last_sample: TensorDictBase | None = None
        self._compute_losses = compiled(self._losses, cfg.compile)

    def _seed_envs(self, seeds: list[int]) -> None:
        """Seeds copy ``i`` of the vector env with ``seeds[i]``, as a single run seeds its env."""
        self.env.set_seed(seeds[0])
        self.env.base_env._env.reset(seed=list(seeds))

    def _stack_agent(self, agents: list[Agent]) -> Agent:
        actor = stack_modules([a.actor for a in agents])
        critic = stack_modules([a.critic for a in agents])
        for name, module in (("actor", actor), ("critic", critic)):
            if not any(isinstance(m, StackedMLP) for m in module.modules()):
                raise TypeError(
                    f"the {name} is not an MLP network that StackedMLP can stack; seeds=[...] trains the "
                    "package's MLP actors and critics (network.*_cells)."
                )
        spec = agents[0].spec
        if self.algorithm.learned_adversary:
            adversary = stack_modules([a.adversary for a in agents])
        else:
            adversary = self.algorithm.make_adversary(
                critic=critic, spec=spec, network=self.cfg.network, alpha=self.alpha
            )
        attack = VertexAdversaryModule(critic, spec, alpha=self.cfg.alpha, search="auto")
        return Agent(actor, critic, adversary, attack, spec)

    def latest_checkpoint(self) -> Path | None:
        """Seed 0's checkpoint of the newest frame every seed has saved (``None`` before the first)."""
        return self.committed[0][0] if self.committed else None

    def seed_agent(self, index: int) -> Agent:
        """Seed ``index``'s networks as a single run's :class:`Agent` (copies, for evaluation)."""
        actor, critic = unstack_module(self.agent.actor, index), unstack_module(self.agent.critic, index)
        adversary = None
        if self.algorithm.learned_adversary:
            adversary = unstack_module(self.agent.adversary, index)
        attack = VertexAdversaryModule(critic, self.agent.spec, alpha=self.cfg.alpha, search="auto")
        return Agent(actor, critic, adversary, attack, self.agent.spec)

    # ------------------------------------------------------------------ update
    def _losses(
        self, sample: TensorDictBase, update_actor: bool, update_adversary: bool
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The sum over seeds of each seed's batch-mean loss, and the per-seed parts (``[S]``)."""
        S = self.num_seeds
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            loss_value, meta = self.loss.loss_value(sample)
            per_seed = _per_seed(loss_value, S)
            total = per_seed.sum()
            out = {"loss_value": per_seed.detach(), "q_pred": _per_seed(meta["pred_value"].detach(), S)}
            if update_actor:
                loss_actor, actor_meta = self.loss.loss_actor(sample)
                loss_actor = _per_seed(loss_actor, S)
                total = total + loss_actor.sum()
                out["loss_actor"] = loss_actor.detach()
                for name, extra in self.algorithm.extra_losses(self.loss, actor_meta).items():
                    extra = _per_seed(extra, S)
                    total = total + extra.sum()
                    out[f"loss_{name}"] = extra.detach()
                for name, value in self.algorithm.extra_metrics(self.loss, actor_meta).items():
                    value = value.detach()  # one per seed already ([S]), or per sample ([..., S, B])
                    out[name] = value if value.shape == (S,) else _per_seed(value, S)
            if update_adversary:
                loss_adversary = _per_seed(self.adversary_loss.adversary_loss(sample)[0], S)
                total = total + loss_adversary.sum()
                out["loss_adversary"] = loss_adversary.detach()
        return total, out

    def vertex_q_gap(self, sample: TensorDictBase) -> list[float]:
        """Per seed: mean ``Q(s, π(s)) - min_v Q(s, mix(π(s), v))`` at the configured α."""
        return vertex_gaps(self.agent, sample).reshape(self.num_seeds, -1).mean(-1).tolist()

    # ------------------------------------------------------------------ loop
    def frames_of(self, data: TensorDictBase) -> int:
        """Frames per seed in a ``[S, T]`` batch."""
        return data.numel() // self.num_seeds

    def progress(self, metrics: list[dict[str, float]], key: str) -> float | None:
        """The mean over the seeds that have ``key``."""
        values = [m[key] for m in metrics if key in m]
        return float(np.mean(values)) if values else None

    def store(self, data: TensorDictBase) -> None:
        """Writes a ``[S, T]`` batch as ``T`` rows of ``S`` transitions; keeps each seed's last 10 returns."""
        self.buffer.extend(data.transpose(0, 1).contiguous())
        done = data["next", "done"].squeeze(-1)
        if done.any():
            returns = data["next", "episode_reward"].squeeze(-1)
            for i, seed_state in enumerate(self.seed_states):
                seed_state.recent_returns = (seed_state.recent_returns + returns[i][done[i]].tolist())[-10:]

    def train_metrics(self) -> list[dict[str, float]]:
        """One metrics dict per seed: its update averages and returns, and the shared counters."""
        s = self.state
        means = {k: np.mean(np.asarray(v), axis=0) for k, v in self.log_acc.items()}
        self.log_acc.clear()
        gaps = self.vertex_q_gap(self.last_sample) if self.last_sample is not None else None
        shared = {"train/alpha": self.alpha.value, "train/updates": s.updates, **self.timing()}
        out = []
        for i, seed_state in enumerate(self.seed_states):
            metrics = {f"train/{k}": float(v[i]) for k, v in means.items()}
            if seed_state.recent_returns:
                metrics["train/episode_return"] = float(np.mean(seed_state.recent_returns))
            if gaps is not None:
                metrics["train/vertex_q_gap"] = gaps[i]
            out.append({**metrics, **shared})
        return out

    def run_evaluation(self) -> list[dict[str, float]]:
        """Every seed's evaluation, as its single run's (:func:`~.trainer.evaluate_run`)."""
        return [
            evaluate_run(seed_cfg, seed_state, self.eval_env, self.seed_agent(i))
            for i, (seed_cfg, seed_state) in enumerate(zip(self.seed_cfgs, self.seed_states, strict=True))
        ]

    def make_collector(self):
        """The exploration policy's collector over the ``S`` envs (frame counts are per seed x ``S``)."""
        cfg, S = self.cfg, self.num_seeds
        policy = make_exploration_policy(cfg, self.agent, self.algorithm)
        remaining = cfg.train.total_frames - self.state.frames
        scaled = to_config(config_to_dict(cfg))
        scaled.train.total_frames = S * cfg.train.total_frames
        scaled.train.frames_per_batch = S * cfg.train.frames_per_batch
        scaled.train.init_random_frames = S * cfg.train.init_random_frames
        return make_collector(
            scaled,
            self.env,
            policy,
            frames_done=scaled.train.total_frames - S * remaining,
            device=self.device,
        )

    # ------------------------------------------------------------------ state
    def seed_run_state(self, index: int) -> RunState:
        """Seed ``index``'s :class:`RunState`: the shared counters with its own evaluations."""
        merged = dict(self.state.__dict__)
        merged.update({k: getattr(self.seed_states[index], k) for k in _PER_SEED_FIELDS})
        return RunState(**merged)

    def seed_state_dict(self, index: int) -> dict[str, Any]:
        """Seed ``index``'s checkpoint, in a single run's layout (plus ``seed_stack``)."""
        agent = self.seed_agent(index)
        losses = {"loss": self.loss, "adversary_loss": self.adversary_loss}
        param_dims = self.slicer.param_dims(self.loss)
        return {
            "run_state": self.seed_run_state(index).__dict__.copy(),
            "actor": agent.actor.state_dict(),
            "critic": agent.critic.state_dict(),
            "adversary": None if agent.adversary is None else agent.adversary.state_dict(),
            **{
                name: self.slicer.cut(loss.state_dict(), index, self.slicer.loss_dims(loss))
                for name, loss in losses.items()
                if loss is not None
            },
            "optimisers": {
                k: self.slicer.cut_optimiser(o, index, param_dims) for k, o in self.optimisers.items()
            },
            "obs_norm": None,
            "rng": get_rng_state(),
            "config": config_to_dict(self.seed_cfgs[index]),
            "seed_stack": {"seeds": self.seeds, "index": index},
        }

    def save_checkpoint(self) -> list[Path]:
        """Writes every seed's single-seed checkpoint (with its own replay rows) into its run folder.

        Every seed writes before any prunes: a kill between two seeds' saves leaves each seed
        the previous common frame to resume from (:meth:`load_seed_checkpoints`). Then each
        seed keeps exactly the job's last ``keep`` common checkpoints.
        """
        paths = [
            manager.save(
                self.seed_state_dict(i),
                self.state.frames,
                single_seed_buffer(self.buffer, i, self.cfg.optim.batch_size),
                prune=False,
            )
            for i, manager in enumerate(self.checkpoints)
        ]
        self.committed = [paths, *self.committed][: self.checkpoints[0].keep]
        self.retain_committed()
        return paths

    def retain_committed(self) -> None:
        """Removes each seed's checkpoints that are not among the job's last ``keep`` common ones."""
        for i, manager in enumerate(self.checkpoints):
            manager.retain([common[i].name for common in self.committed])

    def _common_checkpoints(self, buffers: list) -> tuple[list[dict[str, Any]], list[Path]] | None:
        """Loads every seed's checkpoint at the newest frame all seeds hold a valid one of.

        Fills ``buffers`` (one single-seed buffer per seed); sets :attr:`committed`. Warns
        (:class:`CheckpointWarning`) naming each newer checkpoint left unused and why.

        Returns:
            ``(states, folders)``; ``None`` when no seed has a checkpoint, or when some seed has
            none at all (a kill during the job's first save: the job starts again, as a single
            run killed before its first checkpoint does).

        Raises:
            CheckpointError: every seed has checkpoints, but no frame is valid for all of them.
        """
        folders = [m.folders() for m in self.checkpoints]
        if not any(folders):
            return None
        # sizes first (free); the full check (SHA-256) runs on the frame chosen only
        only = (STATE_FILE, BUFFER_FILE)
        rejected = [
            {p: reason for p in fs if (reason := m.verify(p, hashes=False, only=only)) is not None}
            for m, fs in zip(self.checkpoints, folders, strict=True)
        ]
        while common := _common_frames(valid := _valid_by_frame(folders, rejected)):
            chosen = [by_frame[common[0]] for by_frame in valid]
            states = []
            for manager, path, bad, buffer in zip(self.checkpoints, chosen, rejected, buffers, strict=True):
                try:
                    states.append(manager.read(path, buffer))
                    if (saved := states[-1]["run_state"]["frames"]) != common[0]:
                        raise CheckpointError(f"{STATE_FILE} is at frame {saved}, its name says {common[0]}")
                except CheckpointError as err:
                    bad[path] = str(err)  # and the next common frame is tried
                    break
            else:
                self._warn_unused(folders, rejected, valid, chosen)
                keep = self.checkpoints[0].keep
                self.committed = [[by_frame[f] for by_frame in valid] for f in common[:keep]]
                return states, chosen
        listing = "; ".join(
            f"seed {seed}: "
            + (", ".join(f"{p.name} ({bad.get(p, 'valid')})" for p in fs) if fs else "no checkpoint")
            for seed, fs, bad in zip(self.seeds, folders, rejected, strict=True)
        )
        if not all(folders):
            warnings.warn(
                f"seed-stacked job {self.run_dir}: some seed has no checkpoint yet ({listing}), so no frame "
                "is saved by every seed (a kill during the job's first save): the job starts again from "
                "frame 0, and the seeds' older checkpoints are removed at its first save.",
                CheckpointWarning,
                stacklevel=3,
            )
            return None
        raise CheckpointError(
            f"no frame at which every seed of the job {self.run_dir} has a valid checkpoint: {listing}. "
            "Restore a copy of the damaged files, or move the seeds' checkpoints/ folders away to start "
            "the job again (seed folders trained as separate runs, not by one job, resume as single runs)."
        )

    def _warn_unused(
        self,
        folders: list[list[Path]],
        rejected: list[dict[Path, str]],
        valid: list[dict[int, Path]],
        chosen: list[Path],
    ) -> None:
        """Warns naming each seed's checkpoint newer than the frame the job resumes from, and why."""
        frame, unused = checkpoint_frames(chosen[0]), []
        for seed, fs, bad, path in zip(self.seeds, folders, rejected, chosen, strict=True):
            for newer in fs[: fs.index(path)]:
                at = checkpoint_frames(newer)
                if at == frame:
                    continue  # an older revision at the same frame: not newer
                lacking = [s for s, by_frame in zip(self.seeds, valid, strict=True) if at not in by_frame]
                why = bad.get(newer) or (
                    f"seed(s) {lacking} have no valid checkpoint at frame {at}: a kill between two saves?"
                    if lacking
                    else "another seed's checkpoint at that frame failed its full check"
                )
                unused.append(f"seed {seed} {newer.name} ({why})")
        if unused:
            warnings.warn(
                f"seed-stacked job {self.run_dir}: every seed resumes from frame {frame}, the newest frame "
                f"at which each has a valid checkpoint; newer ones not used: {'; '.join(unused)}.",
                CheckpointWarning,
                stacklevel=4,
            )

    def load_seed_checkpoints(self) -> dict[str, Any] | None:
        """Restores all ``S`` seeds from the newest frame at which each has a valid checkpoint.

        Seeds save one after another, so a kill between two saves, or one seed's damaged
        checkpoint, leaves some seeds newer ones: those are passed over (a
        :class:`CheckpointWarning` names them) for the newest frame common to all.

        Returns:
            The ``resumed`` entry of ``result.json``; ``None`` when there is nothing to resume
            (no seed has a checkpoint, or some seed has none yet).

        Raises:
            CheckpointError: every seed has checkpoints but no frame is valid for all of them
                (each seed's checkpoints and their reasons are listed).
        """
        S, batch = self.num_seeds, self.cfg.optim.batch_size
        single_buffers = [single_seed_buffer(self.buffer, 0, batch) for _ in range(S)]
        found = self._common_checkpoints(single_buffers)
        if found is None:
            return None
        states, paths = found
        self.state = RunState(**states[0]["run_state"])
        for seed_state, state in zip(self.seed_states, states, strict=True):
            for k in _PER_SEED_FIELDS:
                setattr(seed_state, k, state["run_state"][k])
        self.agent.actor.load_state_dict(
            self.slicer.join([s["actor"] for s in states], self.agent.actor.state_dict())
        )
        self.agent.critic.load_state_dict(
            self.slicer.join([s["critic"] for s in states], self.agent.critic.state_dict())
        )
        if self.algorithm.learned_adversary:
            self.agent.adversary.load_state_dict(
                self.slicer.join([s["adversary"] for s in states], self.agent.adversary.state_dict())
            )
        for name, loss in (("loss", self.loss), ("adversary_loss", self.adversary_loss)):
            if loss is not None:
                dims = self.slicer.loss_dims(loss)
                loss.load_state_dict(self.slicer.join([s[name] for s in states], loss.state_dict(), dims))
        param_dims = self.slicer.param_dims(self.loss)
        for key, opt in self.optimisers.items():
            opt.load_state_dict(
                self.slicer.join_optimiser(opt, [s["optimisers"][key] for s in states], param_dims)
            )
        self.buffer.empty()
        if len(single_buffers[0]):  # an empty LazyTensorStorage has no tensors to slice yet
            rows = [b.storage._storage[: len(b)] for b in single_buffers]
            self.buffer.extend(torch.stack(rows, 1))
        self.buffer._writer.load_state_dict(single_buffers[0]._writer.state_dict())
        set_rng_state(states[0]["rng"])
        self._seed_envs([s + self.state.frames for s in self.seeds])  # new episodes, as a resumed single run
        self.alpha.set_frames(self.state.frames)
        return {
            "frame": self.state.frames,
            "updates": self.state.updates,
            "buffer_size": len(self.buffer),
            "checkpoint": paths[0].name,
        }


class _SeedLoggers:
    """One :class:`MetricsLogger` per seed; ``log(step, [metrics per seed])``."""

    def __init__(self, loggers: list[MetricsLogger]) -> None:
        self.loggers = loggers

    def log(self, step: int, metrics: list[dict[str, float]]) -> None:
        for logger, m in zip(self.loggers, metrics, strict=True):
            logger.log(step, m)

    def close(self) -> None:
        for logger in self.loggers:
            logger.close()


def train_seeds(cfg: Config, job_dir: str | Path) -> list[dict[str, Any]]:
    """Trains ``cfg.seeds`` together in ``job_dir``; returns each seed's ``result.json`` content.

    ``job_dir/config.yaml`` holds the job's config; seed ``s`` fills ``job_dir/seed-<s>/`` as a
    single run with ``seed=s`` would (see the module docstring). Every seed folder is locked
    while this runs. With ``cfg.resume`` a job continues from its seeds' checkpoints; a job
    whose seeds all hold a complete ``result.json`` is not trained again.
    """
    cfg = to_config(cfg)
    validate_config(cfg)
    job_dir = Path(job_dir)
    job_dir.mkdir(parents=True, exist_ok=True)
    seed_dirs = [seed_run_dir(job_dir, s) for s in cfg.seeds]
    locks = [RunLock(d) for d in seed_dirs]
    for d, lock in zip(seed_dirs, locks, strict=True):
        d.mkdir(parents=True, exist_ok=True)
        lock.__enter__()
    try:
        return _train_seeds(cfg, job_dir, seed_dirs)
    finally:
        for lock in reversed(locks):
            lock.__exit__(None, None, None)


def _read_complete(run_dir: Path) -> dict[str, Any] | None:
    # a torn result.json warns and counts as missing: the job rebuilds it from the final checkpoint
    result = read_result(run_dir)
    return result if result is not None and result.get("status") == "complete" else None


def _train_seeds(cfg: Config, job_dir: Path, seed_dirs: list[Path]) -> list[dict[str, Any]]:
    done = [_read_complete(d) for d in seed_dirs]
    if all(done):
        if not cfg.resume:
            raise FileExistsError(
                f"{job_dir} already holds the complete runs of seeds {list(cfg.seeds)} and resume=false: "
                "pick another hydra.run.dir rather than overwrite them."
            )
        return done
    current = config_to_dict(cfg)
    saved_path = job_dir / "config.yaml"
    has_checkpoint = any(CheckpointManager(d / "checkpoints").latest_path is not None for d in seed_dirs)
    if has_checkpoint and not cfg.resume:
        raise FileExistsError(f"{job_dir} holds checkpoints and resume=false: pick another hydra.run.dir.")
    # each seed folder against its own saved config, not the job's: another seed group of the same
    # setting may share the job folder (its config.yaml then names other seeds)
    for seed, d in zip(cfg.seeds, seed_dirs, strict=True):
        if CheckpointManager(d / "checkpoints").latest_path is not None:
            check_same_config(d / "config.yaml", config_to_dict(seed_config(cfg, seed)))
    save_yaml_atomic(current, saved_path)
    started, started_at = time.perf_counter(), time.time()
    trainer = SeedStackTrainer(cfg, job_dir)
    for seed_cfg, d in zip(trainer.seed_cfgs, seed_dirs, strict=True):
        save_yaml_atomic(config_to_dict(seed_cfg), d / "config.yaml")
    resumed = trainer.load_seed_checkpoints() if cfg.resume else None
    announce_start(cfg, job_dir, trainer.algorithm.label, resumed)
    resume_step = 0 if resumed is None else resumed["frame"]
    loggers = _SeedLoggers(
        [
            MetricsLogger(
                d,
                cfg.logger.backend,
                config=config_to_dict(seed_cfg),
                project=cfg.logger.project,
                mode=cfg.logger.mode,
                resume_step=resume_step,
                name=f"{cfg.algo.name}-{cfg.env.name}-a{cfg.alpha}-s{seed_cfg.seed}",
                concurrent=True,
                **wandb_grouping(cfg),
            )
            for seed_cfg, d in zip(trainer.seed_cfgs, seed_dirs, strict=True)
        ]
    )
    try:
        with _StopFlag() as stop:
            status = trainer.run(loggers, stop)
            if status != "complete":
                trainer.save_checkpoint()
            elif any(s.final_metrics is None for s in trainer.seed_states):
                metrics = trainer.run_evaluation()
                for seed_state, m in zip(trainer.seed_states, metrics, strict=True):
                    seed_state.final_metrics = m
                loggers.log(trainer.state.frames, metrics)
                trainer.save_checkpoint()
                status = _interrupted_during_final_evaluation(stop, status)
            else:  # resumed from the final checkpoint: no save prunes what a kill left beside it
                trainer.retain_committed()
    finally:
        loggers.close()
    timing = trainer.timing()
    S = trainer.num_seeds
    results = []
    for i, (seed_cfg, d) in enumerate(zip(trainer.seed_cfgs, seed_dirs, strict=True)):
        result = run_result(
            seed_cfg,
            trainer.seed_run_state(i),
            status,
            run_info=trainer.algorithm.run_info(trainer.agent.adversary),
            attack_search=trainer.agent.attack.resolved_search,
            # the job's wall time per 1k steps, shared by its S seeds: each seed's cost
            sec_per_1k_steps=timing["time/sec_per_1k_steps"] / S,
            wall_time_s=time.perf_counter() - started,
            started_at=started_at,
            resumed=resumed,
            device=trainer.device,
            extra={
                "seed_stack": {
                    "seeds": trainer.seeds,
                    "job_dir": str(job_dir),
                    "job_sec_per_1k_steps": timing["time/sec_per_1k_steps"],
                }
            },
        )
        if status == "complete":
            _write_json(d / "result.json", result)
        results.append(result)
    return results
