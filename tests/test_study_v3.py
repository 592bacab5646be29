"""The third edition's scripts (docs/results/hopper-v4-v3) end to end on tiny runs, before any real run.

In its own file so that the suite's xdist workers (``--dist loadfile``) run it beside the other studies'.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
V3 = ROOT / "docs" / "results" / "hopper-v4-v3"


def _env(tmp_path: Path) -> dict[str, str]:
    return {
        **os.environ,
        "WANDB_MODE": "disabled",
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        "OUT": str(tmp_path / "out"),
        "RECORD": str(tmp_path / "record"),
        "EVAL": str(tmp_path / "eval"),
        "REPORT": str(tmp_path / "report"),
        "REPORT_PLOTS": "0",
        "TRAIN_OVERRIDES": "train.total_frames=300 train.init_random_frames=150 train.eval_every=0 "
        "train.eval_episodes=1 train.checkpoint_every=300 optim.batch_size=16 env.max_episode_steps=30",
        # each grid job in its multirun's own process and no sweep figures (their own tests cover them)
        "EVAL_OVERRIDES": "grid.masses=[0.5,1.0] grid.frictions=[1.0] grid.episodes=2 grid.workers=1 "
        "hydra/launcher=basic hydra.callbacks.summary.plots=false",
        "ACTIONS": "[none,vertex:0.1,judge_vertex:0.1]",  # the action axis cut to the cells the scores read
    }


@pytest.mark.slow
def test_third_edition_scripts_train_record_evaluate_and_report(tmp_path):
    """train.sh's single runs file under their setting, record-train records them with slim checkpoints,
    the judges' rule picks the judges, eval / record / report give the design's readings."""
    env = _env(tmp_path)

    def bash(*args):
        proc = subprocess.run(["bash", *map(str, args)], env=env, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
        return proc.stdout

    for setting, seed in (("ear_ddpg", 0), ("ear_ddpg", 1), ("ar_ddpg_1", 0), ("judge_ddpg", 100),
                          ("judge_td3", 100)):  # fmt: skip
        bash(V3 / "train.sh", setting, seed)
    # today's defaults, no preset: the 256-256 ReLU plain critic, unscaled rewards; the study's own budget
    saved = OmegaConf.load(tmp_path / "out" / "train" / "ear_ddpg" / "seed-1" / "config.yaml")
    assert (saved.network.critic_cells, saved.network.critic_layer_norm, saved.env.reward_scale) == (
        [256, 256], False, 1.0)  # fmt: skip
    assert (saved.alpha, saved.seed, saved.train.eval_episodes) == (0.1, 1, 1)  # the test's own eval budget
    shared = yaml.safe_load(
        (tmp_path / "out" / "train" / "ear_ddpg" / ".hydra" / "overrides.yaml").read_text()
    )
    assert "algo=ear_ddpg" in shared and not any(o.startswith("seed=") for o in shared)
    bash(V3 / "reproduce.sh", "record-train")
    record = tmp_path / "record"
    assert sorted(p.name for p in (record / "train" / "ear_ddpg").glob("seed-*")) == ["seed-0", "seed-1"]
    assert (record / "judges" / "train" / "judge_td3" / "seed-100" / "checkpoints").is_dir()  # slim, verified
    own = yaml.safe_load((record / "train" / "ear_ddpg" / "seed-1" / ".hydra" / "overrides.yaml").read_text())
    assert own == [*shared, "seed=1"]  # the command of that single run
    for stage in ("eval", "record", "report"):
        bash(V3 / "reproduce.sh", stage)
    results = json.loads((tmp_path / "report" / "results.json").read_text())
    assert len(results["run_checks"]) == 3  # the judges are no runs of the study
    # the DDPG family's runs were attacked by the judge the rule chose for that family
    from torchrl_robust.evaluation.judges import choose

    judge = choose(record / "judges" / "train")["DDPG"]
    assert {c["judge"] for c in results["run_checks"].values()} == {str(judge)}
    comparisons = results["comparisons"]
    assert {(c["first"], c["second"]) for c in comparisons} == {("EAR-DDPG", "AR-DDPG (1:1)")}
    assert {c["family"] for c in comparisons} == {2}  # the TD3 pair is planned, not run: p = 1 in the family
    primary = {c["metric"] for c in comparisons if c["primary"]}
    assert primary == {"grid_mean", "worst_cell", "judge_attacked"}
    assert {(e["metric"], e["runs"]) for e in results["equivalence"]} >= {
        ("grid_mean", "all"),
        ("worst_cell", "all"),
    }
    assert {e["margin"] for e in results["equivalence"]} == {300.0}
    (cost,) = results["runs_cost"]
    assert (cost["first"], cost["second"], cost["n_first"], cost["n_second"]) == (
        "EAR-DDPG",
        "AR-DDPG (1:1)",
        2,
        1,
    )
    md = (tmp_path / "report" / "results.md").read_text()
    headings = (
        "Planned comparisons", "Equivalence at the margin fixed in advance (±300)", "judge_attacked",
        "verdict (Holm over the primary scores)", "Gait at nominal dynamics",
    )  # fmt: skip
    for heading in headings:
        assert heading in md, heading
    assert "EAR-TD3 − AR-TD3 (1:1)" in md.split("Planned, without runs on both sides yet")[1]
    # a later session, whose $EVAL is gone: the recorded evaluation is not redone (one setting asked for)
    subprocess.run(["rm", "-rf", str(tmp_path / "eval")], check=True)
    again = bash(V3 / "reproduce.sh", "eval", "ear_ddpg")
    assert again.count("already evaluated (resume)") == 2 and "ar_ddpg_1" not in again


@pytest.mark.parametrize(
    ("script", "args", "message"),
    [
        ("train.sh", ("ear_dpg", "0"), "unknown setting 'ear_dpg'"),
        ("train.sh", ("ear_ddpg", "0", "1"), "bad seed '0 1'"),
        ("train.sh", ("ear_ddpg", "x"), "bad seed 'x'"),
        ("train.sh", ("judge_td3", "0"), "the judges train seed 100"),
        ("reproduce.sh", ("eval", "ear_dpg"), "setting 'ear_dpg' has no recorded runs in"),
        ("reproduce.sh", ("report", "ear_ddpg"), "are for the eval stage only, not 'report'"),
        ("reproduce.sh", ("evaluate",), "unknown stage 'evaluate'"),
    ],
)
def test_the_third_editions_scripts_refuse_a_bad_job_line_before_any_work(tmp_path, script, args, message):
    proc = subprocess.run(
        ["bash", str(V3 / script), *args], env=_env(tmp_path), capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert not list(tmp_path.iterdir())


def test_a_setting_folder_refuses_a_run_of_another_setting(tmp_path):
    """train.sh's setting folder holds its seeds' shared overrides: a run of other overrides is refused."""
    job = tmp_path / "out" / "train" / "ear_ddpg" / ".hydra"
    job.mkdir(parents=True)
    (job / "overrides.yaml").write_text("- algo=ear_ddpg\n- optim.gamma=0.9\n")
    env = {**_env(tmp_path), "TRAIN_OVERRIDES": ""}
    proc = subprocess.run(["bash", str(V3 / "train.sh"), "ear_ddpg", "0"], env=env, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode != 0 and "holds seeds of another setting" in proc.stderr
    assert not (tmp_path / "out" / "train" / "ear_ddpg" / "seed-0").exists()
