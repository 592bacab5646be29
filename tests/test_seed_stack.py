"""Seed-vectorised training (``seeds=[...]``): S stacked seeds behave as S single runs.

- one stacked update equals S single-seed updates (parameters and losses, 1e-5), for every
  algorithm, starting from the weights a single run with that seed starts from;
- seeds are independent (own env seeds, own replay rows, own samples);
- each seed writes an ordinary run folder that evaluation, the summary and a single-seed resume read;
- a job resumes all S seeds from their checkpoints, at the newest frame valid for every seed
  (a kill between two seeds' saves, a damaged seed checkpoint), and never prunes that frame.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch
from conftest import tiny_run
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded
from torchrl.modules import MLP

from torchrl_robust import VertexAdversaryModule
from torchrl_robust.config import NetworkConfig, compose_config, config_to_dict, validate_config
from torchrl_robust.evaluation.job import find_runs
from torchrl_robust.evaluation.record import record_sweep
from torchrl_robust.evaluation.sweep import training_records
from torchrl_robust.modules.ensemble import SeedEnsemble, StackedMLP, stack_modules, unstack_module
from torchrl_robust.modules.networks import make_critic
from torchrl_robust.trainers import SeedStackTrainer, load_run, train, train_seeds
from torchrl_robust.trainers.checkpoint import CheckpointError, CheckpointWarning
from torchrl_robust.trainers.seed_buffer import make_seed_replay_buffer, seed_rows
from torchrl_robust.trainers.seed_stack import seed_config, seed_run_dir
from torchrl_robust.trainers.trainer import Trainer, _StopFlag

ALGOS = {
    "ddpg": [],
    "ar_ddpg": ["algo.update_ratio=1"],
    "ar_ddpg_10": ["algo.schedule=extra"],
    "ear_ddpg": [],
    # no target smoothing noise: S single draws of (B, N) are not one draw of (S, B, N)
    "td3": ["algo.policy_noise=0", "algo.policy_delay=1"],
    "ar_td3": ["algo.policy_noise=0", "algo.policy_delay=1"],
    "ear_td3": ["algo.policy_noise=0", "algo.policy_delay=1"],
}


def _cfg(algo: str, seeds=(0, 1), extra=(), **kw):
    overrides = [f"algo={algo}", *ALGOS.get(algo, []), f"seeds=[{','.join(map(str, seeds))}]", "logger=csv"]
    return compose_config(overrides + tiny_run(cells=(16, 16), **kw) + ["env.max_episode_steps=40", *extra])


def _single_state(trainer: Trainer) -> dict[str, torch.Tensor]:
    state = {f"loss.{k}": v for k, v in trainer.loss.state_dict().items()}
    if trainer.adversary_loss is not None:
        state.update({f"adv.{k}": v for k, v in trainer.adversary_loss.state_dict().items()})
    return state


def _stacked_state(stack: SeedStackTrainer, index: int) -> dict[str, torch.Tensor]:
    cut = stack.seed_state_dict(index)
    state = {f"loss.{k}": v for k, v in cut["loss"].items()}
    state.update({f"adv.{k}": v for k, v in cut.get("adversary_loss", {}).items()})
    return state


def _assert_close(a: dict, b: dict, atol: float) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert torch.allclose(a[key].double(), b[key].double(), atol=atol, rtol=0), key


def _batch(num_seeds: int, batch: int, obs_dim: int, act_dim: int, generator) -> TensorDict:
    def r(*shape):
        return torch.rand(num_seeds, batch, *shape, generator=generator) * 2 - 1

    return TensorDict(
        {
            "observation": r(obs_dim),
            "action": r(act_dim),
            "adversary_action": r(act_dim),
            ("next", "executed_action"): r(act_dim),
            ("next", "observation"): r(obs_dim),
            ("next", "reward"): r(1),
            ("next", "done"): torch.zeros(num_seeds, batch, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(num_seeds, batch, 1, dtype=torch.bool),
        },
        [num_seeds, batch],
    )


@pytest.mark.parametrize("algo", list(ALGOS))
def test_stacked_update_equals_single_updates(algo, tmp_path, generator):
    # weight decay makes Adam's step depend on the gradient's scale: a mean over seeds instead of
    # the sum (each seed's gradient divided by S) would show
    cfg = _cfg(algo, seeds=(3, 5), extra=["optim.critic_weight_decay=0.01"])
    stack = SeedStackTrainer(cfg, tmp_path / "job")
    singles = [Trainer(seed_config(cfg, s), tmp_path / f"single-{s}") for s in stack.seeds]
    # seed i of the stack starts exactly where the single run with that seed starts
    for i, single in enumerate(singles):
        _assert_close(_stacked_state(stack, i), _single_state(single), atol=0)
    obs_dim = stack.env.observation_spec["observation"].shape[-1]
    act_dim = stack.agent.spec.shape[-1]
    for _ in range(3):  # three steps: Adam's moments and the soft target update matter too
        sample = _batch(len(singles), 16, obs_dim, act_dim, generator)
        out = stack.update(sample.clone())
        for i, single in enumerate(singles):
            single_out = single.update(sample[i].clone())
            for key, value in single_out.items():
                assert torch.allclose(out[key][i], value, atol=1e-5, rtol=0), key
    for i, single in enumerate(singles):
        _assert_close(_stacked_state(stack, i), _single_state(single), atol=1e-5)
        # and the networks the loss trains are the ones evaluation reads
        agent = stack.seed_agent(i)
        for mine, theirs in ((agent.actor, single.agent.actor), (agent.critic, single.agent.critic)):
            for (k, a), b in zip(mine.state_dict().items(), theirs.state_dict().values(), strict=True):
                assert torch.allclose(a, b, atol=1e-5, rtol=0), k


@pytest.mark.parametrize("algo", ["ddpg", "ar_td3"])
def test_building_a_stack_reads_no_target_parameters_before_its_updater(algo, tmp_path, monkeypatch):
    # TorchRL warns "No target network updater has been associated" on a read of a loss's
    # target_*_params before a SoftUpdate holds them; every study job logged it at start-up,
    # though the updater is attached a line later. The slicer must read the loss's modules directly.
    monkeypatch.setattr("torchrl._utils.RL_WARNINGS", True)  # conftest silences TorchRL's warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        SeedStackTrainer(_cfg(algo), tmp_path / "job")
    assert not [w for w in caught if "No target network updater" in str(w.message)]


def test_stacked_mlp_and_ensemble_equal_their_members(generator):
    torch.manual_seed(0)
    nets = [MLP(in_features=5, out_features=3, num_cells=[8, 8], norm_class=torch.nn.LayerNorm,
                norm_kwargs=[{"normalized_shape": 8}] * 2) for _ in range(4)]  # fmt: skip
    stacked = StackedMLP(nets)
    x = torch.randn(4, 2, 7, 5, generator=generator)
    y = stacked(x)
    for i, net in enumerate(nets):
        assert torch.allclose(y[i], net(x[i]), atol=1e-6)
        member = stacked.member(i)
        assert torch.allclose(member(x[i]), net(x[i]), atol=1e-6)
    with pytest.raises(ValueError, match="leading dimension must be the seed dimension"):
        stacked(torch.randn(3, 5))
    with pytest.raises(ValueError, match="SeedEnsemble"):
        StackedMLP([torch.nn.Sequential(torch.nn.Conv1d(1, 1, 1))])
    # the generic (vmap) path for modules StackedMLP does not know
    mods = [TensorDictModule(torch.nn.Conv1d(2, 2, 1), ["x"], ["y"]) for _ in range(3)]
    ensemble = stack_modules(mods)
    assert isinstance(ensemble, SeedEnsemble) and len(list(ensemble.parameters())) == 2
    td = TensorDict({"x": torch.randn(3, 4, 2, 5, generator=generator)}, [3, 4])
    out = ensemble(td)
    for i, m in enumerate(mods):
        assert torch.allclose(out["y"][i], m(td[i].clone())["y"], atol=1e-6)
        assert torch.allclose(unstack_module(ensemble, i)(td[i].clone())["y"], out["y"][i], atol=1e-6)


def test_vertex_search_on_a_stacked_critic_is_each_seeds_brute_force(generator):
    spec = Bounded(low=torch.tensor([-1.0, 0.0, -0.5]), high=torch.tensor([1.0, 2.0, 0.5]))
    net = NetworkConfig(critic_cells=[16, 16], critic_layer_norm=True)
    critics = []
    for _ in range(3):
        c = make_critic(net)
        c(TensorDict({"observation": torch.randn(2, 4), "action": spec.rand((2,))}, [2]))
        critics.append(c)
    stacked = stack_modules(critics)
    obs = torch.randn(3, 6, 4, generator=generator)
    action = spec.rand((3, 6))
    for search in ("exhaustive", "sign"):
        adv = VertexAdversaryModule(stacked, spec, alpha=0.3, search=search)
        got = adv(TensorDict({"observation": obs, "action": action}, [3, 6]))["adversary_action"]
        for i, critic in enumerate(critics):
            single = VertexAdversaryModule(critic, spec, alpha=0.3, search=search)
            want = single(TensorDict({"observation": obs[i], "action": action[i]}, [6]))["adversary_action"]
            assert torch.equal(got[i], want), search
    with pytest.raises(ValueError, match="do not apply to a SeedEnsemble"):
        VertexAdversaryModule(stacked, spec, factored=True)


def test_seed_buffer_samples_each_seed_independently():
    rb = make_seed_replay_buffer(num_seeds=3, capacity=50, batch_size=64)
    # row t holds seed i's value 100 * i + t
    values = torch.arange(20.0).unsqueeze(-1) + 100 * torch.arange(3.0)
    rb.extend(TensorDict({"v": values.unsqueeze(-1)}, [20, 3]))
    batch = rb.sample()["v"].squeeze(-1)
    assert batch.shape == (3, 64)
    for i in range(3):
        assert ((batch[i] >= 100 * i) & (batch[i] < 100 * i + 20)).all()
    # independent draws: the seeds do not share their row indices
    assert not torch.equal(batch[0], batch[1] - 100)
    assert torch.equal(seed_rows(rb, 2)["v"].squeeze(-1), values[:, 2])


def test_bad_seeds_are_refused():
    with pytest.raises(ValueError, match="distinct"):
        validate_config(compose_config(["seeds=[1,1]"]))
    with pytest.raises(ValueError, match="obs_norm"):
        validate_config(compose_config(["seeds=[0,1]", "env.obs_norm=true"]))
    with pytest.raises(ValueError, match="train_seeds"):
        train(compose_config(["seeds=[0,1]", *tiny_run()]), "/tmp/never-written")


@pytest.mark.slow
def test_job_writes_ordinary_run_folders_and_resumes(tmp_path):
    cfg = _cfg("ear_ddpg", seeds=(0, 1), frames=600, random_frames=200, checkpoint_every=300, eval_episodes=2)
    job = tmp_path / "job"
    results = train_seeds(cfg, job)
    assert [r["seed"] for r in results] == [0, 1] and all(r["status"] == "complete" for r in results)
    # different env seeds, different data: the two seeds' evaluations and first transitions differ
    assert results[0]["final_eval_return"] != results[1]["final_eval_return"]
    for seed in (0, 1):
        run = seed_run_dir(job, seed)
        result = json.loads((run / "result.json").read_text())
        assert result["seed"] == seed and result["seed_stack"]["seeds"] == [0, 1]
        assert result["final_q_bias_ratio"] is not None and result["attack_search"] == "exhaustive"
        keys = {line.split(",")[1] for line in (run / "metrics.csv").read_text().splitlines()[1:]}
        assert {"train/loss_value", "eval/return", "eval/q_bias_ratio", "eval/attack_drop"} <= keys
        _, _, agent = load_run(run)  # evaluation reads a seed folder as any run folder
        assert agent.frames == 600 and agent.complete

    # a kill after the first checkpoint: the job resumes both seeds from frame 300
    for seed in (0, 1):
        run = seed_run_dir(job, seed)
        (run / "result.json").unlink()
        for ckpt in (run / "checkpoints").glob("checkpoint-*600"):
            for f in ckpt.iterdir():
                f.unlink()
            ckpt.rmdir()
    # a resume with another config is refused, seed folder by seed folder
    changed = seed_config(cfg, 0)
    changed.seeds, changed.optim.gamma = [0, 1], 0.9
    with pytest.raises(ValueError, match=r"seed-0 holds a checkpoint of a run with another config"):
        train_seeds(changed, job)
    # another seed group of the setting, sharing the job folder, rewrote its config.yaml: no matter
    other = seed_config(cfg, 5)
    other.seed, other.seeds = 0, [5]
    OmegaConf.save(config_to_dict(other), job / "config.yaml")
    again = train_seeds(cfg, job)
    assert [r["resumed"]["frame"] for r in again] == [300, 300]
    assert all(r["status"] == "complete" and r["frames"] == 600 for r in again)


@pytest.mark.slow
def test_checkpoint_round_trip_and_single_seed_resume(tmp_path):
    cfg = _cfg("ar_td3", seeds=(0, 2), frames=400, random_frames=200, checkpoint_every=400)
    job = tmp_path / "job"
    stack = SeedStackTrainer(cfg, job)

    class _Quiet:
        def log(self, *a):
            pass

    with _StopFlag() as stop:
        assert stack.run(_Quiet(), stop) == "complete"
    stack.save_checkpoint()
    saved = [stack.seed_state_dict(i) for i in range(2)]
    again = SeedStackTrainer(cfg, job)
    assert again.load_seed_checkpoints()["frame"] == 400
    assert len(again.buffer) == len(stack.buffer) == 400
    assert torch.equal(seed_rows(again.buffer, 1)["observation"], seed_rows(stack.buffer, 1)["observation"])
    for i in range(2):
        restored = again.seed_state_dict(i)
        for part in ("actor", "critic", "adversary", "loss", "adversary_loss"):
            for k, v in saved[i][part].items():
                assert torch.equal(restored[part][k], v), (part, k)
        for name, opt in saved[i]["optimisers"].items():
            for p, moments in opt["state"].items():
                for k, v in moments.items():
                    got = restored["optimisers"][name]["state"][p][k]
                    assert torch.equal(torch.as_tensor(got), torch.as_tensor(v)), (name, p, k)
    # a seed's folder is a single run's: a single-seed trainer resumes it
    run = seed_run_dir(job, 2)
    single = Trainer(seed_config(cfg, 2), run)
    state, _ = single.checkpoints.load(single.buffer)
    single.load_state_dict(state)
    assert single.state.frames == 400 and len(single.buffer) == 400
    assert torch.equal(single.agent.actor.state_dict()["module.0.module.0.weight"],
                       saved[1]["actor"]["module.0.module.0.weight"])  # fmt: skip


@pytest.mark.slow
def test_hydra_multirun_job_of_seeds_is_read_as_single_runs(tmp_path):
    root = Path(__file__).resolve().parents[1]
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, str(root / "run.py"), "-m", "algo=ddpg", "seeds=[4,5]", "logger=csv",
           *tiny_run(frames=400, random_frames=200), "env.max_episode_steps=40",
           f"hydra.sweep.dir={sweep}"]  # fmt: skip
    subprocess.run(cmd, check=True, cwd=root, env={**os.environ, "WANDB_MODE": "disabled"})
    records = training_records(sweep)
    assert sorted(r["seed"] for r in records) == [4, 5]
    assert all(Path(r["run_dir"]).name == f"seed-{r['seed']}" for r in records)


@pytest.mark.slow
def test_seed_jobs_of_one_setting_record_into_one_folder(tmp_path):
    """Two sessions' jobs of one setting (seeds 4-5, then 6) add up in the record; another is refused."""
    root = Path(__file__).resolve().parents[1]
    common = [sys.executable, str(root / "run.py"), "algo=ddpg", "logger=csv",
              *tiny_run(frames=400, random_frames=200), "env.max_episode_steps=40"]  # fmt: skip
    env = {**os.environ, "WANDB_MODE": "disabled"}
    for session, seeds in (("a", "[4,5]"), ("b", "[6]")):
        cmd = [*common, f"seeds={seeds}", f"hydra.run.dir={tmp_path / session / 'ddpg'}"]
        subprocess.run(cmd, check=True, cwd=root, env=env, capture_output=True)
    record = tmp_path / "record" / "train"
    (tmp_path / "a" / "ddpg" / "seed-5" / "result.json").unlink()  # seed 5 "unfinished": not recorded
    assert record_sweep(tmp_path / "a", record, training=True) == ["ddpg/seed-4"]
    assert record_sweep(tmp_path / "b", record, training=True) == ["ddpg/seed-6"]
    assert sorted(r["seed"] for r in training_records(record)) == [4, 6]  # the earlier seed stays
    assert [p.name for p in find_runs(record)] == ["seed-4", "seed-6"]  # checkpoint=<record> finds both
    shared = (record / "ddpg" / ".hydra" / "overrides.yaml").read_text()
    own = (record / "ddpg" / "seed-6" / ".hydra" / "overrides.yaml").read_text()
    assert "seeds=" not in shared and "seeds=" not in own and own.endswith("- seed=6\n")
    assert own.startswith(shared)
    cfg, _, agent = load_run(record / "ddpg" / "seed-6")
    assert cfg.seed == 6 and agent.complete and agent.frames == 400  # the slim checkpoint loads as a run
    # a job of another setting under the same name must not be mixed into those seeds
    overrides = tmp_path / "b" / "ddpg" / ".hydra" / "overrides.yaml"
    overrides.write_text(overrides.read_text() + "- optim.gamma=0.9\n")
    with pytest.raises(ValueError, match="different settings"):
        record_sweep(tmp_path / "b", record, training=True)
    # nor may a single run under that name replace the recorded seeds
    single = tmp_path / "c" / "ddpg" / ".hydra"
    single.mkdir(parents=True)
    (single / "overrides.yaml").write_text("- algo=ddpg\n")
    with pytest.raises(ValueError, match=r"is a single run, but .* already records seed-stacked seeds"):
        record_sweep(tmp_path / "c", record, training=True)
    assert sorted(r["seed"] for r in training_records(record)) == [4, 6]


# ---------------------------------------------------------------------- issue 39: a job's S saves
class _Killed(BaseException):
    """A SIGKILL at an exact point, as an exception no handler catches (save() re-raises it)."""


def _kill_save_of(monkeypatch, manager) -> None:
    def killed(*args, **kwargs):
        raise _Killed

    monkeypatch.setattr(manager, "save", killed)


def _names(manager) -> list[str]:
    return [p.name for p in manager.folders()]


def _stack(tmp_path: Path) -> SeedStackTrainer:
    return SeedStackTrainer(_cfg("ddpg", extra=["optim.buffer_size=1000"]), tmp_path / "job")


def test_a_kill_between_two_seeds_saves_resumes_from_the_common_frame(tmp_path, monkeypatch):
    stack = _stack(tmp_path)
    stack.state.frames = 1000
    stack.save_checkpoint()
    stack.state.frames = 2000
    _kill_save_of(monkeypatch, stack.checkpoints[1])  # killed after seed 0's save, before seed 1's
    with pytest.raises(_Killed):
        stack.save_checkpoint()
    assert [len(_names(m)) for m in stack.checkpoints] == [2, 1]
    again = _stack(tmp_path)
    with pytest.warns(
        CheckpointWarning, match=r"resumes from frame 1000.*seed 0 checkpoint-000000002000 \(seed"
    ):
        assert again.load_seed_checkpoints()["frame"] == 1000
    # the retention: the resumed job is killed between the seeds' saves again; seed 0 now holds
    # 2000-r1 and the abandoned 2000, and must still keep 1000, the last frame both seeds have
    again.state.frames = 2000
    _kill_save_of(monkeypatch, again.checkpoints[1])
    with pytest.raises(_Killed):
        again.save_checkpoint()
    third = _stack(tmp_path)
    with pytest.warns(CheckpointWarning, match=r"resumes from frame 1000"):
        assert third.load_seed_checkpoints()["frame"] == 1000
    third.state.frames = 2000
    third.save_checkpoint()  # both seeds written: each keeps the job's last two common frames
    assert _names(third.checkpoints[0]) == ["checkpoint-000000002000-r2", "checkpoint-000000001000"]
    assert _names(third.checkpoints[1]) == ["checkpoint-000000002000", "checkpoint-000000001000"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", CheckpointWarning)  # nothing is passed over any more
        assert _stack(tmp_path).load_seed_checkpoints()["checkpoint"] == "checkpoint-000000002000-r2"


def test_a_kill_during_the_jobs_first_save_starts_it_again(tmp_path, monkeypatch):
    stack = _stack(tmp_path)
    stack.state.frames = 1000
    _kill_save_of(monkeypatch, stack.checkpoints[1])
    with pytest.raises(_Killed):
        stack.save_checkpoint()
    again = _stack(tmp_path)
    with pytest.warns(CheckpointWarning, match=r"some seed has no checkpoint yet.*starts again from frame 0"):
        assert again.load_seed_checkpoints() is None
    again.state.frames = 1000
    again.save_checkpoint()  # the abandoned checkpoint goes once both seeds have one
    assert [_names(m) for m in again.checkpoints] == [
        ["checkpoint-000000001000-r1"],
        ["checkpoint-000000001000"],
    ]


def test_one_damaged_seed_checkpoint_falls_back_to_the_newest_common_frame(tmp_path):
    stack = _stack(tmp_path)
    for frames in (1000, 2000):
        stack.state.frames = frames
        stack.save_checkpoint()
    damaged = stack.checkpoints[1].folders()[0] / "state.pt"
    data = bytearray(damaged.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size: only the full check (SHA-256) finds it
    damaged.write_bytes(bytes(data))
    again = _stack(tmp_path)
    with pytest.warns(CheckpointWarning) as caught:
        assert again.load_seed_checkpoints()["frame"] == 1000
    message = str(caught[0].message)
    assert "seed 1 checkpoint-000000002000 (state.pt does not match its SHA-256" in message
    assert "seed 0 checkpoint-000000002000 (seed(s) [1] have no valid checkpoint" in message
    (stack.checkpoints[0].folders()[1] / "buffer.pt").write_bytes(b"x")  # and seed 0's 1000 too: none left
    with pytest.raises(
        CheckpointError, match=r"no frame at which every seed .* has a valid checkpoint"
    ) as err:
        _stack(tmp_path).load_seed_checkpoints()
    assert "seed 0: checkpoint-000000002000 (valid), checkpoint-000000001000 (buffer.pt is 1 bytes" in str(
        err.value
    )
