"""Reliability probes: each one a failure a user hit, turned into the clear error or the kept data."""

import csv
import json
import multiprocessing as mp
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import pytest
import torch
from conftest import make_critic, tiny_run
from torchrl.data import Bounded

from torchrl_robust import VertexAdversaryModule, mix_actions
from torchrl_robust.config import compose_config
from torchrl_robust.trainers import train, train_seeds
from torchrl_robust.trainers.checkpoint import CheckpointWarning
from torchrl_robust.trainers.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]


def _rows(run_dir: Path) -> list[tuple[int, str]]:
    with (run_dir / "metrics.csv").open() as f:
        return [(int(r["step"]), r["key"]) for r in csv.DictReader(f)]


def test_non_finite_loss_stops_before_the_optimiser_step(tmp_path):
    cfg = compose_config([*tiny_run(env="Pendulum-v1", cells=(8,)), "logger=none", "algo=ear_ddpg"])
    trainer = Trainer(cfg, tmp_path)
    batch = trainer.env.rollout(32, break_when_any_done=False)  # random actions, both players
    batch["next", "reward"][3] = float("nan")
    before = [p.detach().clone() for p in trainer.loss.parameters()]
    with pytest.raises(FloatingPointError, match=r"non-finite loss at update 0 .*NaN/inf rewards"):
        trainer.update(batch)
    for p, p0 in zip(trainer.loss.parameters(), before, strict=True):
        assert torch.equal(p, p0)  # no step was taken: the weights are still the last good ones
    assert trainer.state.updates == 0


def test_vertex_module_refuses_nan_states_and_out_of_box_actions():
    spec = Bounded(-torch.ones(2), torch.ones(2))
    adv = VertexAdversaryModule(make_critic(3, 2), spec, 0.1)
    from tensordict import TensorDict

    td = TensorDict({"observation": torch.randn(4, 3), "action": spec.rand((4,))}, [4])
    adv(td.clone())
    bad = td.clone()
    bad["observation"][1, 0] = float("nan")
    with pytest.raises(ValueError, match="non-finite input"):
        adv(bad)
    bad = td.clone()
    bad["action"][2] = torch.tensor([1.5, 0.0])
    strict = VertexAdversaryModule(adv.critic, spec, 0.1, out_of_box="error")
    with pytest.raises(ValueError, match=r"outside the action box \(by up to 0.5"):
        strict(bad.clone())
    # the default searches it clipped into the box, as the env runs it
    clipped = bad.clone()
    clipped["action"] = clipped["action"].clamp(-1, 1)
    torch.testing.assert_close(adv(bad.clone())["adversary_action"], adv(clipped)["adversary_action"])


def test_sign_search_on_a_lazy_critic_or_one_that_ignores_the_action():
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torchrl.modules import MLP, ValueOperator

    spec = Bounded(-torch.ones(2), torch.ones(2))
    td = TensorDict({"observation": torch.randn(4, 3), "action": spec.rand((4,))}, [4])
    lazy = ValueOperator(MLP(out_features=1, num_cells=[8]), in_keys=["observation", "action"])
    with pytest.raises(ValueError, match="uninitialised \\(lazy\\) layers"):
        VertexAdversaryModule(lazy, spec, 0.1, "sign", value_key="state_action_value")(td.clone())
    blind = TensorDictModule(
        lambda obs, act: obs.sum(-1, keepdim=True), ["observation", "action"], ["state_action_value"]
    )
    with pytest.raises(ValueError, match="does not depend on 'action'"):
        VertexAdversaryModule(blind, spec, 0.1, "sign")(td.clone())


def test_mix_actions_checks_a_tensor_alpha():
    a, b = torch.zeros(3), torch.ones(3)
    torch.testing.assert_close(mix_actions(a, b, torch.tensor(0.25)), torch.full((3,), 0.25))
    with pytest.raises(ValueError, match="outside \\[0, 1\\]"):
        mix_actions(a, b, torch.tensor(2.0))


def _tiny_hopper(frames: int = 1500, **train_kw) -> list[str]:
    return [*tiny_run(frames=frames, random_frames=300, eval_every=500, eval_episodes=1, log_every=250,
                      **train_kw), "logger=csv", "algo=ear_ddpg"]  # fmt: skip


def test_a_kill_between_the_final_checkpoint_and_result_json_finishes_idempotently(tmp_path):
    cfg = compose_config(_tiny_hopper(checkpoint_every=500))
    first = train(cfg, tmp_path)
    rows = _rows(tmp_path)
    checkpoints = sorted(p.name for p in (tmp_path / "checkpoints").glob("checkpoint-*"))
    (tmp_path / "result.json").unlink()  # as if killed right after the final checkpoint
    second = train(cfg, tmp_path)
    assert _rows(tmp_path) == rows  # no second final evaluation, no duplicated rows
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("checkpoint-*")) == checkpoints  # no -r1
    assert second["final_eval_return"] == first["final_eval_return"]
    assert second["final_q_bias"] == first["final_q_bias"]
    assert json.loads((tmp_path / "result.json").read_text())["status"] == "complete"


def _train_in_child(overrides: list[str], run_dir: str) -> None:
    import warnings

    warnings.simplefilter("ignore")
    sys.stdout = sys.stderr = open(os.devnull, "w")
    train(compose_config(overrides), run_dir)


@pytest.mark.slow
def test_kill_anywhere_soak_ends_complete_with_exact_metric_rows(tmp_path):
    """>= 20 SIGKILLs at random moments (checkpoint writes included) of one short run, then it finishes.

    Children are forked from this process, which has imported torch already, so a restart costs a
    fraction of a second and the kills land all over the run, not in interpreter start-up.
    """
    # The kill window scales with the uninterrupted run's own length, so that on a fast idle machine
    # and a contended one alike the 20 kills land before the run can finish (a fixed 0.05-2 s window
    # let an idle CI machine finish the run after 18 kills, 2026-12-21). Twenty windows of mean
    # elapsed / 40 add up to half the run's time, and every restart also loses the work since the
    # last checkpoint (one every 100 frames), so the kills span checkpoint writes and resumes alike.
    overrides = _tiny_hopper(frames=2000, checkpoint_every=100)
    reference, soaked = tmp_path / "reference", tmp_path / "soaked"
    began = time.monotonic()
    train(compose_config(overrides), reference)
    window = min(2.0, max(0.1, (time.monotonic() - began) / 20))
    ctx = mp.get_context("fork")
    rng = random.Random(0)
    kills = 0
    started = time.monotonic()
    while kills < 20 and time.monotonic() - started < 600:
        child = ctx.Process(target=_train_in_child, args=(overrides, str(soaked)))
        child.start()
        child.join(rng.uniform(0.05, window))
        if child.is_alive():
            os.kill(child.pid, signal.SIGKILL)
            child.join()
            kills += 1
        elif (soaked / "result.json").exists():
            break
    assert kills >= 20, f"only {kills} kills (windows up to {window:.2f} s) landed before the run finished"
    result = train(compose_config(overrides), soaked)  # the last, uninterrupted attempt
    assert result["status"] == "complete" and result["frames"] == 2000
    rows = _rows(soaked)
    assert not [k for k, n in Counter(rows).items() if n > 1]  # no duplicated (step, key)
    assert set(rows) == set(_rows(reference))  # the same rows as a run never killed


def _grow_past_the_file_size_limit(write, path: str) -> None:
    # the kernel's own kill mid-write: the first write that grows a file past 64 bytes gets SIGXFSZ, whose
    # default action ends the process, as a SIGKILL between two write calls would
    import resource

    signal.signal(signal.SIGXFSZ, signal.SIG_DFL)  # Python ignores it at start-up (writes fail instead)
    resource.setrlimit(resource.RLIMIT_FSIZE, (64, 64))
    write({"algo": {"name": "ear_ddpg", "update_ratio": 1}, "padding": "x" * 4096}, path)


@pytest.mark.parametrize("writer", ["save_yaml_atomic", "OmegaConf.save"])
def test_a_config_yaml_killed_mid_write_keeps_the_previous_one_whole(tmp_path, writer):
    """The kill soak's find (2026-12-21): a SIGKILL inside ``config.yaml``'s write left a torn file, and
    the resume that read it failed on a missing ``algo.name``. The run folder's config is written aside and
    renamed; OmegaConf's own save, which writes in place, is the control that shows the probe can fail.
    """
    from omegaconf import OmegaConf

    from torchrl_robust._files import save_yaml_atomic

    path = tmp_path / "config.yaml"
    OmegaConf.save({"algo": {"name": "ddpg"}}, path)
    write = save_yaml_atomic if writer == "save_yaml_atomic" else OmegaConf.save
    child = mp.get_context("fork").Process(target=_grow_past_the_file_size_limit, args=(write, str(path)))
    child.start()
    child.join(60)
    assert child.exitcode == -signal.SIGXFSZ  # killed inside the write, not finished
    if writer == "save_yaml_atomic":
        assert OmegaConf.load(path) == {"algo": {"name": "ddpg"}}
    else:
        assert OmegaConf.load(path) != {"algo": {"name": "ddpg"}}  # torn: the in-place write is unsafe


def test_a_config_yaml_torn_before_atomic_writes_names_the_file_and_the_fix(tmp_path):
    cfg = compose_config(_tiny_hopper(frames=400, checkpoint_every=200))
    train(cfg, tmp_path)
    (tmp_path / "result.json").unlink()  # a run killed after its last checkpoint, to be resumed
    config = tmp_path / "config.yaml"
    config.write_text(config.read_text()[:40])  # what an in-place write killed half-way left
    with pytest.raises(ValueError, match=r"config\.yaml cannot be read .*delete it and rerun"):
        train(cfg, tmp_path)
    config.unlink()  # the fix the message names
    assert train(cfg, tmp_path)["status"] == "complete"


def test_a_metrics_file_cut_by_a_kill_resumes_and_is_never_misread(tmp_path):
    """The soak's finding: a kill between creating metrics.csv and writing its header left it empty.

    Every later attempt then died on it (an IndexError) and the run could never finish; a
    torn last row could be read back as a number with lost digits.
    """
    from torchrl_robust.trainers.metrics import MetricsLogger

    path = tmp_path / "metrics.csv"
    for cut, resume_step in (("", 0), ("", 500), ("st", 0)):
        path.write_text(cut)
        logger = MetricsLogger(tmp_path, resume_step=resume_step)
        logger.log(10, {"train/loss_value": 1.5})
        logger.close()
        assert _rows(tmp_path) == [(10, "train/loss_value")]
    path.write_text(
        "step,key,value\r\n250,eval/return,12.5\r\n500,eval/return,13\r\n500,train/loss_value,0.1"
    )
    MetricsLogger(tmp_path, resume_step=500).close()  # the last row lost its line end (0.125?): dropped
    assert _rows(tmp_path) == [(250, "eval/return"), (500, "eval/return")]
    path.write_text("step,key,value\r\n250,eval/return,12.5\r\n500,eval/ret\r\n")
    MetricsLogger(tmp_path, resume_step=500).close()
    assert _rows(tmp_path) == [(250, "eval/return")]


def _checkpoint_names(run_dir: Path) -> list[str]:
    return sorted(p.name for p in (run_dir / "checkpoints").glob("checkpoint-*"))


def test_a_torn_result_json_or_a_missed_pointer_swap_finishes_from_the_final_checkpoint(tmp_path):
    cfg = compose_config(_tiny_hopper(frames=1000, checkpoint_every=500))
    first = train(cfg, tmp_path)
    rows, checkpoints = _rows(tmp_path), _checkpoint_names(tmp_path)
    # a torn or empty result.json (a copy cut short, a full disk): rebuilt from the final checkpoint
    for torn in ("", '{"status": "complete", "algo": "ear_d'):
        (tmp_path / "result.json").write_text(torn)
        with pytest.warns(CheckpointWarning, match=r"result\.json is unreadable"):
            again = train(cfg, tmp_path)
        assert again["status"] == "complete" and again["final_eval_return"] == first["final_eval_return"]
        assert again["resumed"]["frame"] == 1000 and json.loads((tmp_path / "result.json").read_text())
        assert _rows(tmp_path) == rows and _checkpoint_names(tmp_path) == checkpoints  # nothing redone
    # a kill between the final checkpoint's rename and the `latest` swap: the complete folder is used
    (tmp_path / "checkpoints" / "latest").write_text(checkpoints[0])
    (tmp_path / "result.json").unlink()
    again = train(cfg, tmp_path)
    assert again["resumed"]["checkpoint"] == checkpoints[-1]  # not 500 frames trained again
    assert again["final_q_bias"] == first["final_q_bias"]
    assert _rows(tmp_path) == rows and _checkpoint_names(tmp_path) == checkpoints


def _stacked_tiny(frames: int = 300) -> list[str]:
    return ["algo=ddpg", "seeds=[0,1]", "logger=csv", "env.max_episode_steps=40", "optim.buffer_size=1000",
            *tiny_run(frames=frames, random_frames=100, checkpoint_every=100, cells=(8,), batch=16,
                      log_every=50)]  # fmt: skip


@pytest.mark.slow
def test_a_seed_stacked_job_killed_in_any_checkpoint_window_resumes_and_finishes(tmp_path, monkeypatch):
    """Each seed's rename and each seed's pointer swap, at every save: the job resumes and finishes.

    One job runs to completion while every such moment is captured: right after the event, the job
    folder is copied, which is what a SIGKILL at that instant leaves on disk. Each copy is then
    resumed; it must end at the same frame count with result.json, the metric rows of the job never
    killed, and each seed's checkpoints pruned to two.
    """
    cfg = compose_config(_stacked_tiny())
    job, snapshots = tmp_path / "job", tmp_path / "killed"
    real_replace = os.replace
    taken: list[tuple[Path, int]] = []  # (the copy, the common frame it must resume from)

    def replace_and_snapshot(src, dst):
        real_replace(src, dst)
        dst = Path(dst)
        if dst.parent.name != "checkpoints" or not (
            dst.name == "latest" or dst.name.startswith("checkpoint-")
        ):
            return
        seed = dst.parent.parent.name
        event = "pointer" if dst.name == "latest" else "rename"
        frame = int((dst.read_text() if event == "pointer" else dst.name).split("-")[1])
        # seed 1's folder renamed: every seed has a complete checkpoint at this frame
        expected = frame if seed == "seed-1" else frame - 100
        copy = snapshots / f"{len(taken):02d}-{seed}-{event}-{frame}"
        shutil.copytree(job, copy)
        taken.append((copy, expected))

    monkeypatch.setattr(os, "replace", replace_and_snapshot)
    reference = train_seeds(cfg, job)
    monkeypatch.setattr(os, "replace", real_replace)
    assert len(taken) == 3 * 2 * 2  # saves at 100, 200 and 300 (the final one); 2 seeds; 2 events
    for copy, expected in taken:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CheckpointWarning)  # the resume names what it passed over
            results = train_seeds(cfg, copy)
        for seed, result, ref in zip((0, 1), results, reference, strict=True):
            run = copy / f"seed-{seed}"
            assert result["status"] == "complete" and result["frames"] == 300, copy.name
            assert (result["resumed"] or {"frame": 0})["frame"] == expected, copy.name
            assert json.loads((run / "result.json").read_text())["status"] == "complete"
            rows = _rows(run)
            assert not [k for k, n in Counter(rows).items() if n > 1], copy.name  # no duplicated (step, key)
            assert set(rows) == set(_rows(job / f"seed-{seed}")), copy.name
            assert len(_checkpoint_names(run)) == 2, copy.name
            if expected == 300:  # resumed from the final checkpoint: its final evaluation, not a new one
                assert result["final_eval_return"] == ref["final_eval_return"], copy.name
    # and a torn result.json in a finished job: rebuilt from the seeds' final checkpoints
    (job / "seed-1" / "result.json").write_text('{"status": "comp')
    with pytest.warns(CheckpointWarning, match=r"seed-1/result\.json is unreadable"):
        results = train_seeds(cfg, job)
    assert [r["final_eval_return"] for r in results] == [r["final_eval_return"] for r in reference]
    assert json.loads((job / "seed-1" / "result.json").read_text())["status"] == "complete"


def test_the_benchmarks_record_no_run_that_stopped_early(tmp_path):
    """A SIGTERM makes train return `interrupted`: the benchmarks' jobs must not write its curve as done."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from reference_parity import require_complete
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    with pytest.raises(RuntimeError, match=r"stopped at 59600 frames \(interrupted\): no JSON written"):
        require_complete({"status": "interrupted", "frames": 59600}, tmp_path)
    require_complete({"status": "complete", "frames": 200000}, tmp_path)  # a finished run passes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl's parent-death signal is Linux's")
def test_a_killed_benchmark_takes_its_pool_workers_with_it(tmp_path):
    """Killing a benchmark's ``train`` by its PID must not leave its workers training on, unseen."""
    pid_file = tmp_path / "worker.pid"
    script = f"""
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
sys.path.insert(0, {str(ROOT / "benchmarks")!r})
from job_pool import die_with_parent  # the standard library only: the workers start in seconds

def job(path):
    open(path, "w").write(str(os.getpid()))
    time.sleep(120)  # a job of hours, as far as this test is concerned

if __name__ == "__main__":
    with ProcessPoolExecutor(1, initializer=die_with_parent) as pool:
        pool.submit(job, {str(pid_file)!r}).result()
"""
    (tmp_path / "bench.py").write_text(script)  # a file: the pool's spawned worker re-imports its __main__
    parent = subprocess.Popen([sys.executable, str(tmp_path / "bench.py")])
    deadline = time.monotonic() + 300  # generous: CI runs this beside other tests and training jobs
    while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
        assert parent.poll() is None, "the pool's parent exited before its worker started"
        time.sleep(0.1)
    worker = int(pid_file.read_text())
    parent.kill()  # SIGKILL: the pool's own shutdown never runs
    parent.wait()
    deadline = time.monotonic() + 30
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(worker), f"worker {worker} outlived its killed parent"


def _alive(pid: int) -> bool:
    try:  # a zombie is gone for this purpose: it trains no more
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"
