"""The run-folder lock: one launch per run folder, with real processes; a dead holder leaves no lock."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from torchrl_robust.trainers.lock import LOCK_FILE, RunLock, RunLockedError

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "WANDB_MODE": "disabled", "PYTHONUNBUFFERED": "1"}


def _hold(run_dir: Path) -> subprocess.Popen:
    """Another process that takes the lock, says so, and sleeps."""
    code = textwrap.dedent(
        f"""
        import time
        from torchrl_robust.trainers.lock import RunLock
        lock = RunLock({str(run_dir)!r}).acquire()
        print("locked", flush=True)
        time.sleep(300)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_a_second_holder_is_refused_with_the_first_ones_details(tmp_path):
    holder = _hold(tmp_path)
    try:
        with pytest.raises(RunLockedError) as err:
            RunLock(tmp_path).acquire()
        message = str(err.value)
        assert f"in use by pid {holder.pid} on host " in message and "started 20" in message
        assert f"kill {holder.pid}" in message
    finally:
        holder.kill()
        holder.wait()


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    holder = _hold(tmp_path)
    holder.send_signal(signal.SIGKILL)  # no cleanup code runs: the kernel drops the flock
    holder.wait()
    assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == holder.pid  # stale details remain
    with RunLock(tmp_path) as lock:  # but the lock is free
        assert lock.held and lock.holder()["pid"] == os.getpid()
    assert not lock.held


def test_release_lets_the_next_one_in_and_double_acquire_is_refused(tmp_path):
    lock = RunLock(tmp_path / "new").acquire()  # creates the folder
    with pytest.raises(RuntimeError, match="already held by this RunLock"):
        lock.acquire()
    with pytest.raises(RunLockedError):  # a second RunLock in the same process conflicts too
        RunLock(tmp_path / "new").acquire()
    lock.release()
    lock.release()  # idempotent
    RunLock(tmp_path / "new").acquire().release()


def test_train_on_a_locked_folder_fails_before_touching_it(tmp_path):
    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers import train

    with RunLock(tmp_path):
        with pytest.raises(RunLockedError, match=f"in use by pid {os.getpid()}"):
            train(compose_config(["train.total_frames=100"]), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [LOCK_FILE]  # no config.yaml, no checkpoints


def test_two_launches_of_one_run_the_second_exits_at_once(tmp_path):
    """Two real ``run.py`` processes on one run folder: the second fails fast, naming the first."""
    run_dir = tmp_path / "run"
    args = [
        sys.executable,
        str(ROOT / "run.py"),
        "env=Hopper-v4",
        "algo=ddpg",
        "train.total_frames=200000",
        "train.eval_every=0",
        "network.actor_cells=[16]",
        "network.critic_cells=[16]",
        "logger=none",
        f"hydra.run.dir={run_dir}",
    ]
    first = subprocess.Popen(
        args, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        deadline = time.time() + 120
        while not (run_dir / "config.yaml").exists():  # written under the lock
            assert first.poll() is None and time.time() < deadline, first.stdout.read()[-3000:]
            time.sleep(0.2)
        started = time.time()
        second = subprocess.run(args, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
        assert second.returncode != 0
        assert f"in use by pid {first.pid}" in second.stdout + second.stderr, second.stderr[-3000:]
        assert time.time() - started < 60  # at once: imports and Hydra, no training
        assert first.poll() is None  # the first run goes on
        assert not (run_dir / "result.json").exists()
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
