"""Real runs through ``python run.py`` on Hopper-v4 (a few thousand frames each)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import tiny_run

ROOT = Path(__file__).resolve().parents[1]
# plumbing, not learning: two evaluations, two checkpoints and four log rows a run are what the tests read
FRAMES, RANDOM = 1000, 250
LEARNING = FRAMES - RANDOM  # gradient steps at utd 1
TINY = tiny_run(
    frames=FRAMES, random_frames=RANDOM, eval_every=500, eval_episodes=2, cells=(32, 32), batch=64,
    checkpoint_every=500, log_every=250,
)  # fmt: skip
# every test here trains through run.py in a subprocess (CI runs them; -m "not slow" skips them)
pytestmark = pytest.mark.slow


def _env():
    return {**os.environ, "WANDB_MODE": "disabled", "PYTHONUNBUFFERED": "1"}


def run_py(run_dir, *overrides, check=True, timeout=300):
    cmd = [sys.executable, str(ROOT / "run.py"), *TINY, "logger=csv", *overrides, f"hydra.run.dir={run_dir}"]
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"run.py failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
        )
    return proc


def metrics(run_dir):
    with open(Path(run_dir) / "metrics.csv") as f:
        return [(int(r["step"]), r["key"], float(r["value"])) for r in csv.DictReader(f)]


CASES = {
    "ddpg": ["algo=ddpg"],
    "ear": ["algo=ear_ddpg", "alpha=0.1"],
    "ar_alternate_k3": ["algo=ar_ddpg", "alpha=0.1", "algo.update_ratio=3", "algo.schedule=alternate"],
    "ar_extra_k3": ["algo=ar_ddpg", "alpha=0.1", "algo.update_ratio=3", "algo.schedule=extra"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Runs the four cases, two at a time (2 cores)."""
    root = tmp_path_factory.mktemp("runs")
    procs, out = [], {}
    names = list(CASES)
    for i in range(0, len(names), 2):
        batch = []
        for name in names[i : i + 2]:
            cmd = [
                sys.executable,
                str(ROOT / "run.py"),
                *TINY,
                "logger=csv",
                *CASES[name],
                f"hydra.run.dir={root / name}",
            ]
            batch.append(
                (
                    name,
                    subprocess.Popen(
                        cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
                    ),
                )
            )
        for name, p in batch:
            log, _ = p.communicate(timeout=300)
            assert p.returncode == 0, log[-4000:]
            out[name] = root / name
        procs.extend(batch)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_run_writes_results_and_metrics(runs, name):
    run_dir = runs[name]
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "complete" and result["frames"] == FRAMES
    assert result["env"] == "Hopper-v4"
    assert result["sec_per_1k_steps"] > 0
    assert (
        result["final_eval_return"] is not None
        and result["best_eval_return"] >= result["final_eval_return"] - 1e-6
    )
    assert (run_dir / "config.yaml").exists() and (run_dir / ".hydra" / "config.yaml").exists()
    assert (run_dir / "checkpoints" / "latest").exists()
    keys = {k for _, k, _ in metrics(run_dir)}
    for key in (
        "train/loss_value",
        "train/loss_actor",
        "train/q_pred",
        "train/vertex_q_gap",
        "eval/return",
        "eval/return_vertex_adversary",
        "time/sec_per_1k_steps",
        "time/fps",
        "train/episode_return",
    ):
        assert key in keys, key
    if name.startswith("ar"):
        assert "train/loss_adversary" in keys
    # 750 learning frames at utd 1 -> 750 gradient steps
    assert result["updates"]["critic"] == LEARNING


def test_ar_update_counts_match_k(runs):
    alt = json.loads((runs["ar_alternate_k3"] / "result.json").read_text())["updates"]
    extra = json.loads((runs["ar_extra_k3"] / "result.json").read_text())["updates"]
    # alternate: one player per step, adversary at step % 4 == 0 (188 of the 750 steps)
    every_4th = len(range(0, LEARNING, 4))
    assert alt["adversary"] == every_4th and alt["actor"] == LEARNING - every_4th
    # extra: protagonist every step, adversary every 3rd on top (250)
    assert extra["actor"] == LEARNING and extra["adversary"] == len(range(0, LEARNING, 3))
    ear = json.loads((runs["ear"] / "result.json").read_text())["updates"]
    assert ear == {"critic": LEARNING, "actor": LEARNING, "adversary": 0}


def test_same_seed_same_metrics(runs, tmp_path):
    run_py(tmp_path / "again", *CASES["ear"])
    first = [(s, k, v) for s, k, v in metrics(runs["ear"]) if not k.startswith("time/")]
    second = [(s, k, v) for s, k, v in metrics(tmp_path / "again") if not k.startswith("time/")]
    assert first == second


def test_rerun_of_a_complete_run_does_not_retrain(runs):
    run_dir = runs["ddpg"]
    before = (run_dir / "result.json").read_text()
    proc = run_py(run_dir, *CASES["ddpg"])
    assert (run_dir / "result.json").read_text() == before
    assert "complete" in proc.stdout


def _wait_for_checkpoint(run_dir, proc, timeout=240):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if (run_dir / "checkpoints" / "latest").exists():
            return
        assert proc.poll() is None, proc.stdout.read()[-3000:]
        time.sleep(0.2)
    raise AssertionError("no checkpoint appeared")


def _start(run_dir, *overrides):
    cmd = [sys.executable, str(ROOT / "run.py"), *TINY, "logger=csv", *overrides, f"hydra.run.dir={run_dir}"]
    return subprocess.Popen(
        cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def test_sigkill_then_resume(tmp_path):
    run_dir = tmp_path / "killed"
    overrides = ["algo=ear_ddpg", "train.total_frames=1500", "train.checkpoint_every=500"]
    proc = _start(run_dir, *overrides)
    _wait_for_checkpoint(run_dir, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    checkpoint = (run_dir / "checkpoints" / "latest").read_text().strip()
    assert not (run_dir / "result.json").exists()
    run_py(run_dir, *overrides)
    result = json.loads((run_dir / "result.json").read_text())
    assert result["frames"] == 1500 and result["status"] == "complete"
    resumed = result["resumed"]
    assert resumed is not None and resumed["checkpoint"] == checkpoint
    assert resumed["frame"] >= 500 and resumed["buffer_size"] == resumed["frame"]
    assert resumed["updates"] == resumed["frame"] - RANDOM  # learning started after the random frames
    assert result["updates"]["critic"] == 1500 - RANDOM  # counters continued, not restarted
    steps = [s for s, k, _ in metrics(run_dir) if k == "train/updates"]
    assert steps == sorted(steps) and len(steps) == len(set(steps))  # no duplicated rows after resume


def test_sigterm_saves_a_checkpoint(tmp_path):
    run_dir = tmp_path / "terminated"
    overrides = [
        "algo=ddpg",
        "train.total_frames=20000",
        "train.checkpoint_every=10000",
        "train.eval_every=0",
    ]
    proc = _start(run_dir, *overrides)
    deadline = time.time() + 120
    while not (run_dir / "metrics.csv").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)
    proc.send_signal(signal.SIGTERM)
    log, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, log[-3000:]
    latest = (run_dir / "checkpoints" / "latest").read_text().strip()
    frames = int(latest.split("-")[1])
    assert 0 < frames < 20000
    assert not (run_dir / "result.json").exists()


def test_wandb_offline_writes_a_run(tmp_path):
    run_dir = tmp_path / "wandb"
    run_py(run_dir, "algo=ddpg", "train.total_frames=1000", "logger=wandb", "logger.mode=offline")
    assert list((run_dir / "wandb").glob("offline-run-*")), list(run_dir.iterdir())
    assert (run_dir / "metrics.csv").exists()


def test_logger_none_writes_no_metrics(tmp_path):
    run_dir = tmp_path / "quiet"
    run_py(run_dir, "algo=ddpg", "train.total_frames=1000", "logger=none")
    assert not (run_dir / "wandb").exists() and not (run_dir / "metrics.csv").exists()
    assert json.loads((run_dir / "result.json").read_text())["status"] == "complete"


def test_bad_config_fails_before_work(tmp_path):
    proc = run_py(tmp_path / "bad", "alpha=1.5", check=False)
    assert proc.returncode != 0 and "alpha=1.5 is outside [0, 1]" in proc.stderr + proc.stdout
    assert not (tmp_path / "bad" / "checkpoints").exists()
    proc = run_py(tmp_path / "typo", "algo.alpah=0.1", check=False)
    assert proc.returncode != 0 and "alpah" in proc.stderr + proc.stdout


def test_multirun_local_launcher(tmp_path):
    sweep = tmp_path / "sweep"
    cmd = [
        sys.executable,
        str(ROOT / "run.py"),
        "-m",
        "algo=ddpg,ar_ddpg,ear_ddpg",
        "seed=0",
        "hydra/launcher=local",
        *TINY,
        "train.total_frames=1000",
        "logger=csv",
        f"hydra.sweep.dir={sweep}",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    results = [json.loads(p.read_text()) for p in sweep.glob("*/result.json")]
    assert sorted(r["algo"] for r in results) == ["ar_ddpg", "ddpg", "ear_ddpg"]
    # two jobs at a time: the first two overlap, and no moment has three running
    spans = sorted((r["started_at"], r["finished_at"]) for r in results)
    assert spans[1][0] < spans[0][1]
    assert not (spans[2][0] < spans[0][1] and spans[2][0] < spans[1][1])


def test_ou_noise_on_the_protagonist_runs(tmp_path):
    """Tessler's exploration (OU on the protagonist, which needs InitTracker) through the real CLI."""
    cmd = [
        sys.executable, str(ROOT / "run.py"), "env=Pendulum-v1", "algo=ar_ddpg", "exploration.noise=ou",
        "exploration.target=protagonist", "train.total_frames=400", "train.init_random_frames=100",
        "train.eval_episodes=1", "logger=none", f"hydra.run.dir={tmp_path}",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((tmp_path / "result.json").read_text())["frames"] == 400
