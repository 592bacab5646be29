import re
from pathlib import Path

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
