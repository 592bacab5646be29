"""Regression tests for the review findings: checkpoints, noise in ParallelEnv, curriculum on resume."""

import os

import pytest
import torch
from conftest import tiny_run
from torchrl.envs import Compose, DoubleToFloat, GymEnv, ParallelEnv, TransformedEnv

from torchrl_robust import ActionMixTransform, check_alpha, mix_actions
from torchrl_robust.config import compose_config
from torchrl_robust.trainers import CheckpointManager, MetricsLogger, mix_transform
from torchrl_robust.trainers.trainer import Trainer, training_alpha


def test_saving_twice_at_one_frame_count_never_loses_the_checkpoint(tmp_path, monkeypatch):
    ckpt = CheckpointManager(tmp_path, keep=1)
    ckpt.save({"v": 1}, frames=100)
    real_replace = os.replace

    def crash_on_folder_rename(src, dst):
        if str(src).endswith(".tmp") and "checkpoint-" in str(src):
            raise KeyboardInterrupt("killed mid-save")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_folder_rename)
    with pytest.raises(KeyboardInterrupt):
        ckpt.save({"v": 2}, frames=100)
    monkeypatch.setattr(os, "replace", real_replace)
    assert ckpt.load()[0] == {"v": 1}  # the previous one is intact
    ckpt.save({"v": 3}, frames=100)
    assert ckpt.load()[0] == {"v": 3}
    assert len([p for p in tmp_path.glob("checkpoint-*") if p.is_dir()]) == 1


def _noisy_hopper():
    return TransformedEnv(
        GymEnv("Hopper-v4"), Compose(DoubleToFloat(), ActionMixTransform(alpha=0.5, noise_std=0.3))
    )


def test_mixed_action_noise_applies_in_parallel_env_and_can_be_switched_off():
    env = ParallelEnv(2, _noisy_hopper, mp_start_method="fork")
    try:
        td = env.reset()
        spec = env.full_action_spec_unbatched
        td["action"], td["adversary_action"] = (
            spec["action"].rand((2,)) * 0.5,
            spec["adversary_action"].rand((2,)) * 0.5,
        )
        out = env.step(td.clone())
        mixed = mix_actions(td["action"], td["adversary_action"], 0.5)
        assert not torch.allclose(out["next", "executed_action"], mixed)  # noise reached the workers
        assert (out["next", "executed_action"].abs() <= 1).all()  # and was clipped to the box
    finally:
        env.close()
    single = _noisy_hopper()
    single.transform[-1].explore = False
    td = single.reset()
    td["action"], td["adversary_action"] = torch.zeros(3), torch.ones(3)
    torch.testing.assert_close(single.step(td)["next", "executed_action"], torch.full((3,), 0.5))


def test_curriculum_alpha_is_consistent_at_start_and_after_resume(tmp_path):
    cfg = compose_config(
        [*tiny_run(env="Pendulum-v1", cells=(8,)), "algo=ear_ddpg", "algo.alpha_curriculum=true",
         "algo.curriculum_every=100", "algo.curriculum_step=0.01", "alpha=0.1", "logger=none"]
    )  # fmt: skip
    first = Trainer(cfg, tmp_path / "a")
    assert mix_transform(first.env).alpha == first.loss.alpha == 0.0
    first.state.frames = 550
    state = first.state_dict()
    second = Trainer(cfg, tmp_path / "b")
    second.load_state_dict(state)
    expected = training_alpha(cfg, 550)
    assert expected == pytest.approx(0.05)
    assert mix_transform(second.env).alpha == pytest.approx(expected)
    assert second.loss.alpha == pytest.approx(expected) == second.agent.adversary.alpha
    # one owner: every training component reads the same schedule object, the attack its own
    owner = second.alpha
    assert mix_transform(second.env).alpha_schedule is owner
    assert second.loss.alpha_schedule is owner and second.agent.adversary.alpha_schedule is owner
    assert second.agent.attack.alpha_schedule is not owner and second.agent.attack.alpha == 0.1
    owner.step(5000)  # the curriculum moves every component at once
    assert mix_transform(second.env).alpha == second.loss.alpha == second.agent.adversary.alpha == 0.1


def test_metrics_rows_of_an_interrupted_attempt_are_dropped(tmp_path):
    log = MetricsLogger(tmp_path, "csv")
    log.log(50, {"a": 1.0})
    log.log(100, {"a": 2.0})
    log.close()
    again = MetricsLogger(tmp_path, "csv", resume_step=50)
    again.log(100, {"a": 3.0})
    again.close()
    rows = (tmp_path / "metrics.csv").read_text().splitlines()
    assert rows == ["step,key,value", "50,a,1", "100,a,3"]
    fresh = MetricsLogger(tmp_path, "csv", resume_step=0)  # no checkpoint: start clean
    fresh.close()
    assert (tmp_path / "metrics.csv").read_text().splitlines() == ["step,key,value"]


@pytest.mark.parametrize("bad", [True, torch.tensor([0.1, 0.2]), "0.1", None])
def test_check_alpha_rejects_non_numbers(bad):
    with pytest.raises(ValueError, match="outside"):
        check_alpha(bad)


def test_check_alpha_accepts_scalar_tensor():
    alpha = torch.tensor(0.3)
    assert check_alpha(alpha) is alpha
