import json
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


def _python_blocks():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_readme_python_block_runs(tmp_path, monkeypatch):
    """The reuse example runs as a reader would paste it (the tutorial's blocks: tests/test_docs.py)."""
    monkeypatch.chdir(tmp_path)
    blocks = _python_blocks()
    assert len(blocks) == 1 and len(blocks[0].splitlines()) <= 16
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    data = namespace["data"]
    assert data["next", "executed_action"].shape == data["action"].shape  # the env ran the mix
    assert namespace["actor"].module[0].weight.grad is not None  # the loss trained the actor


def test_readmes_links_resolve():
    """Every relative link of the front door points at a file of the repository (the site's pages)."""
    text = (ROOT / "README.md").read_text()
    targets = [t for t in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text) if not t.startswith("http")]
    assert any(t.startswith("docs/") for t in targets)
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert not missing, missing


def test_readmes_headline_table_is_the_studys_results():
    """The Hopper-v4 table of the README, row for row, from the second edition's results.json."""
    import statistics

    results = json.loads((ROOT / "docs" / "results" / "hopper-v4" / "results.json").read_text())
    readme = (ROOT / "README.md").read_text().splitlines()
    labels = ["DDPG", "AR-DDPG (10:1)", "AR-DDPG (1:1)", "EAR-DDPG", "TD3", "AR-TD3 (1:1)", "EAR-TD3"]
    for label in labels:
        scores, iqm = results["per_algorithm"][label], results["aggregates"][label]
        checks = [c["q_bias_ratio"] for run, c in results["run_checks"].items() if run.split("|")[0] == label]
        q = statistics.median(checks)
        cost = next(c for c in results["same_vm_cost"] if c["label"] == label and c["seeds"] == 1)
        ratio = f"{q:.2f}" if q < 1 else f"{q:.1f}"
        row = (
            f"| {label} | {scores['grid_mean']['n']} | {scores['grid_mean']['mean']:.0f} | "
            f"{scores['worst_cell']['mean']:.0f} | {scores['judge_attacked']['mean']:.0f} | "
            f"{iqm['iqm']:.0f} [{iqm['iqm_ci_low']:.0f}, {iqm['iqm_ci_high']:.0f}] | {ratio} | "
            f"{cost['ratio_median']:.2f} |"
        )
        assert row in readme, row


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
