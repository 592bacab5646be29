"""A bad command fails at once, in one line that names the key in CLI terms, and writes nothing."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_robust.app import UsageError, check_command_line, remove_fresh_run_dir

ROOT = Path(__file__).resolve().parents[1]

# (overrides, what the one-line error must say); each is launched as a real run.py process
BAD_COMMANDS = [
    (["env.name=Hoper-v4"], "env.name='Hoper-v4' is not a registered gymnasium env"),
    (["env.name=CartPole-v1"], "env.name='CartPole-v1' has a Discrete action space"),
    (["algo.name=../../../../escape_algo"], "algo.name='../../../../escape_algo' is not a plain id"),
    (["env.name=../../escaped"], "env.name='../../escaped' is not a plain id"),
    (["seed=-1"], "seed=-1 must be in [0, 2**32 - 1]"),
    (["env=Hopper-v6"], "env=Hopper-v6 has no config (conf/env/Hopper-v6.yaml); shipped: "),
    (["train.total_frames=0"], "train.total_frames=0 must be positive"),
    (["alpha=nan"], "alpha=nan is outside [0, 1]"),
    (["+algo.alpah=0.1"], "unknown config key(s) ['algo.alpah']"),
    (["env=Humanoid-v4"], "use algo.search=auto"),
    (
        ["algo=ear_ddpg", "algo.name=ddpg"],
        "algo.name='ddpg' does not match the selected algorithm (ear_ddpg)",
    ),
    (["seeds=[]"], "seeds=[] must be a non-empty list"),
]


def test_bad_commands_fail_in_one_line_and_leave_no_folder(tmp_path):
    env = {**os.environ, "WANDB_MODE": "disabled"}
    procs = []
    for i, (overrides, _) in enumerate(BAD_COMMANDS):
        cwd = tmp_path / f"cmd{i}" / "work"
        cwd.mkdir(parents=True)
        cmd = [sys.executable, str(ROOT / "run.py"), *overrides, "logger=none"]
        pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
        procs.append((cwd, subprocess.Popen(cmd, cwd=cwd, env=env, **pipes)))
    for (overrides, message), (_, proc) in zip(BAD_COMMANDS, procs):
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 2, (overrides, out, err)
        lines = [line for line in err.splitlines() if line.startswith("run.py: error: ")]
        assert len(lines) == 1 and message in lines[0], (overrides, err)
        assert "Traceback" not in err and "Hydra's exception formatting" not in err, (overrides, err)
    # nothing was written: not in any working directory, not above them (env.name=../.. cannot escape)
    left = [p for p in tmp_path.rglob("*") if p.name not in ("work",) and not p.name.startswith("cmd")]
    assert not left, left


def test_algorithm_schemas_are_not_selectable_and_help_describes_the_app(tmp_path):
    env = {**os.environ, "WANDB_MODE": "disabled"}
    help_text = subprocess.run(
        [sys.executable, str(ROOT / "run.py"), "--help"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    ).stdout  # fmt: skip
    assert "Action-robust reinforcement learning" in help_text
    algo_line = next(line for line in help_text.splitlines() if line.startswith("algo:"))
    assert "ear_ddpg" in algo_line and "_schema" not in algo_line
    proc = subprocess.run(
        [sys.executable, str(ROOT / "run.py"), "algo=ddpg_schema", "logger=none"], cwd=tmp_path, env=env,
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode != 0 and "Could not find 'algo/ddpg_schema'" in proc.stderr
    assert not list(tmp_path.rglob("*.yaml"))


def test_check_command_line_accepts_sweeps_and_points_to_env_name():
    conf = ROOT / "conf"
    check_command_line(["-m", "algo=ddpg,ear_ddpg", "env=Hopper-v4,Walker2d-v5", "seed=0,1"], conf)
    with pytest.raises(
        UsageError, match=r"env=InvertedPendulum-v3 has no config.*env.name=InvertedPendulum-v3"
    ):
        check_command_line(["env=Hopper-v4,InvertedPendulum-v3"], conf)
    with pytest.raises(UsageError, match="not a plain id"):
        check_command_line(["++algo.name=a/../b"], conf)


def test_remove_fresh_run_dir_keeps_a_folder_that_holds_a_run(tmp_path):
    fresh = tmp_path / "outputs" / "runs" / "x"
    (fresh / ".hydra").mkdir(parents=True)
    (fresh / "run.log").write_text("")
    assert remove_fresh_run_dir(fresh, stop_at=tmp_path)
    assert not (tmp_path / "outputs").exists()  # the empty parents went too
    run = tmp_path / "outputs" / "runs" / "y"
    (run / ".hydra").mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    assert not remove_fresh_run_dir(run, stop_at=tmp_path)
    assert (run / "config.yaml").exists()
