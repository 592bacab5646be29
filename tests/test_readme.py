import json
import math
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_robust.evaluation.cost import same_vm_cost

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Set-up: two commands.*?```bash\n(.*?)```", text, re.S).group(1)
    return [line for line in block.splitlines() if line and not line.startswith("#")]


def test_ci_runs_the_readme_test_command():
    install_and_run, install_and_test = _readme_commands()
    ci = (ROOT / ".ci" / "run").read_text()
    assert install_and_test in ci.splitlines()
    assert "pytest" in install_and_test and "constraints.txt" in install_and_test
    assert "run.py algo=ear_ddpg env=Hopper-v4 alpha=0.1" in install_and_run


def test_constraints_pin_cpu_torch():
    pins = dict(
        line.split("==") for line in (ROOT / "constraints.txt").read_text().splitlines() if "==" in line
    )
    assert pins["torch"] == "2.13.0"
    for package in ("torchrl", "tensordict", "gymnasium", "mujoco", "hydra-core", "wandb"):
        assert package in pins, package


def _python_blocks():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    """The component examples run top to bottom in one namespace, as a reader would paste them."""
    monkeypatch.chdir(tmp_path)
    blocks = _python_blocks()
    assert len(blocks) >= 4
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)


def _table_commands(prefix):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Commands") : text.index("### Robustness evaluation")]
    return [c for c in re.findall(r"`([^`]+)`", section) if c.startswith(prefix)]


def test_every_run_py_command_in_the_readme_composes(tmp_path):
    """Each `python run.py ...` of the command table composes (launchers, presets) and validates."""
    from hydra import compose, initialize_config_dir

    from torchrl_robust.config import register_configs, to_config, validate_config

    register_configs()
    commands = _table_commands("python run.py")
    assert len(commands) >= 12
    for command in commands:
        args = shlex.split(re.sub(r"<[^>]+>", str(tmp_path), command))[2:]
        overrides = [a for a in args if a != "-m"]
        # a multirun's comma lists: compose the first value of each
        # (a comma inside [...] is a list's, not the sweep's: seeds=[0,1,2])
        sweep_comma = r",(?![^\[]*\])"
        overrides = [
            re.split(sweep_comma, o)[0] if "=" in o and not o.startswith("hydra") else o for o in overrides
        ]
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=overrides, return_hydra_config=True)
        validate_config(to_config({k: v for k, v in cfg.items() if k != "hydra"}))


@pytest.mark.slow
def test_benchmark_commands_run(tmp_path):
    """The README's benchmark scripts, with tiny budgets."""
    assert len(_table_commands("python benchmarks/")) == 3
    env = {**os.environ, "WANDB_MODE": "disabled"}
    out = tmp_path / "speed.json"
    cases = "ddpg,ar_1_extra,ear,floor"
    cmd = [sys.executable, "benchmarks/train_speed.py", "--env", "Pendulum-v1", "--frames-per-round", "50",
           "--rounds", "1", "--warmup", "100", "--cases", cases, "--out", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["case"]: r for r in json.loads(out.read_text())["rows"]}
    assert (
        set(rows) == {"ddpg", "ar_1_extra", "ear", "floor"} and rows["ar_1_extra"]["ratio_to_ar_1_extra"] == 1
    )
    # each case names its algorithm as the report does, so a study report can pair it with its runs
    assert [rows[c]["label"] for c in ("ddpg", "ar_1_extra", "ear", "floor")] == [
        "DDPG", "AR-DDPG (1:1)", "EAR-DDPG", None]  # fmt: skip
    cost = {c["label"]: c for c in same_vm_cost(json.loads(out.read_text()), "AR-DDPG (1:1)")}
    assert cost["AR-DDPG (1:1)"]["ratio_median"] == 1 and cost["EAR-DDPG"]["ratio_median"] > 0
    out = tmp_path / "vertex.json"
    cmd = [sys.executable, "benchmarks/vertex_search.py", "--dims", "3", "--batches", "4", "--out", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert {r["search"] for r in json.loads(out.read_text())} == {"exhaustive", "sign"}
    out = tmp_path / "parity.json"
    cmd = [sys.executable, "benchmarks/learning_parity.py", "--frames", "1200", "--random-frames", "600",
           "--seeds", "0", "--jobs", "1", "--eval-episodes", "1", "--workdir", str(tmp_path),
           "--out", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    parity = json.loads(out.read_text())
    assert {r["side"] for r in parity["rows"]} == {"project", "hand"}
    assert all(math.isfinite(r["return"]) and r["episode_length"] >= 1 for r in parity["rows"])


def test_command_1s_time_is_the_benchmarks():
    """The time next to command 1 is the EAR-DDPG benchmark's rate over the main job's learning frames."""
    rows = json.loads((ROOT / "benchmarks" / "results_hopper_cpu.json").read_text())["rows"]
    rate = next(r["sec_per_1k_median"] for r in rows if r["case"] == "ear")
    comment = " ".join(
        line for line in (ROOT / "README.md").read_text().splitlines() if line.startswith(("#    ", "# 1."))
    )
    assert f"{rate:.1f} s / 1k learning frames" in comment
    hours = rate * (1_000_000 - 10_000) / 1000 / 3600
    assert f"about {round(hours)} h" in comment


def test_readmes_reference_parity_rows_are_the_generated_ones():
    """The README's side-by-side table is benchmarks/reference_parity/results.md's, row for row."""
    generated = (ROOT / "benchmarks" / "reference_parity" / "results.md").read_text().splitlines()
    rows = [line for line in generated if line.startswith("| TD3 |") or line.startswith("| DDPG |")]
    readme = (ROOT / "README.md").read_text().splitlines()
    assert rows and all(row in readme for row in rows)


def test_readmes_reference_parity_prose_is_the_generated_curves():
    """The sentences under the table: when SB3's run first ran full episodes, how long the project's ran."""
    runs = json.loads((ROOT / "benchmarks" / "reference_parity" / "results.json").read_text())["runs"]
    curve = {(r["impl"], r["algo"], r["seed"]): r["curve"] for r in runs}
    sb3, ours = curve[("sb3", "td3", 0)], curve[("project", "td3", 0)]
    first_full = next(c["frames"] for c in sb3 if c["episode_length"] == 1000)
    falls = sum(c["episode_length"] < 150 for c in ours if c["frames"] <= 220_000)
    text = " ".join((ROOT / "README.md").read_text().split())
    assert f"hopped full-length episodes from {first_full // 1000}k" in text
    assert falls > len([c for c in ours if c["frames"] <= 220_000]) / 2  # "fell within 150 steps for most"
    assert f"episodes of about {round(ours[-1]['episode_length'], -2):.0f} steps" in text
    assert f"at 100k, {ours[9]['return']:.0f}," in text and ours[9]["frames"] == 100_000
