"""docs/results/learning/main_job.sh: each job trains through run.py (a run of seconds) and records.

The script's jobs differ only in their settings' overrides; these tests run the real script end to end
on Hopper-v4 with the budget shrunk (its ``TRAIN_OVERRIDES``) and the record written outside the
checkout (``RECORD_ROOT``), so a wrong override, an unknown setting or a report that loses a run fails
here rather than two hours into a job.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import tiny_run
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "results" / "learning" / "main_job.sh"


def _script(*args: str, tmp_path: Path, job: str, check: bool = True) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "JOB": job,
        "OUT": str(tmp_path / "out"),
        "RECORD_ROOT": str(tmp_path / "record"),
        "TRAIN_OVERRIDES": " ".join(tiny_run(frames=400, random_frames=200, eval_every=200)),  # 2 marks
        "WANDB_MODE": "disabled",
        # the script calls `python`: this interpreter's, also where the venv is not activated
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
    }
    return subprocess.run(
        ["bash", str(SCRIPT), *args], env=env, capture_output=True, text=True, check=check, timeout=600
    )


@pytest.mark.parametrize(
    "job, setting, record, result, expected",
    [
        # the ladder's noise rung: the main job's EAR-DDPG with the noise on the protagonist's action
        ("noise", "ear_ddpg_protagonist", "record_noise", "noise_job.json",
         {"algo.name": "ear_ddpg", "exploration.target": "protagonist", "alpha": 0.1}),
        # issue 35's pilot: the SAC family at the same budget and evaluation
        ("sac_pilot", "ear_sac", "record_sac_pilot", "sac_pilot.json",
         {"algo.name": "ear_sac", "exploration.target": "mixed", "alpha": 0.1}),
    ],
)  # fmt: skip
def test_a_job_trains_its_setting_and_records_it(tmp_path, job, setting, record, result, expected):
    _script("train", setting, "3", tmp_path=tmp_path, job=job)
    _script("report", tmp_path=tmp_path, job=job)
    run = tmp_path / "record" / record / setting / "seed-3"
    # the studies' record: small files, the run's overrides and a slim final checkpoint that loads as the run
    assert sorted(p.name for p in run.iterdir()) == [".hydra", "checkpoints", "config.yaml", "metrics.csv",
                                                     "result.json"]  # fmt: skip
    from torchrl_robust.trainers.runs import load_run

    _, _, agent = load_run(run)
    assert agent.complete and agent.frames == 400
    cfg = OmegaConf.load(run / "config.yaml")
    for key, value in expected.items():
        assert OmegaConf.select(cfg, key) == value, key
    assert cfg.seed == 3 and cfg.env.name == "Hopper-v4"
    table = json.loads((tmp_path / "record" / result).read_text())
    assert [(r["variant"], r["seed"]) for r in table["runs"]] == [(setting, 3)]
    assert table["table"][setting]["runs"] == 1 and any(setting in line for line in table["markdown"])
    # the per-seed table reads the gait at each evaluation mark the run's metrics.csv holds
    rows = [line.split(",") for line in (run / "metrics.csv").read_text().splitlines()[1:]]
    marks = sorted({int(step) for step, key, _ in rows if key == "eval/episode_length"})
    (only,) = table["runs"]
    assert len(marks) == 2 and len(only["gaits_by_mark"].replace(" ", "")) == len(marks)
    assert set(only["gaits_by_mark"]) <= set("hsf ")
    assert "gait at each evaluation mark" in table["markdown"][-3]


def test_a_setting_outside_the_job_is_refused_by_name(tmp_path):
    done = _script("train", "ear_ddpg", "0", tmp_path=tmp_path, job="noise", check=False)
    assert done.returncode == 2
    assert "unknown setting 'ear_ddpg' for JOB=noise: one of ear_ddpg_protagonist" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "record, result, flags",
    [
        ("record", "pilot.json", []),
        ("record2", "pilot2.json", []),
        ("record_main", "main_job.json", []),
        ("record_noise", "noise_job.json", ["--marks"]),  # main_job.sh reports the later jobs with marks
    ],
)
def test_committed_learning_tables_are_what_their_records_give(tmp_path, monkeypatch, record, result, flags):
    """Each committed table (the learning README quotes it line for line) is pilot_table.py of its record."""
    learning = ROOT / "docs" / "results" / "learning"
    out = tmp_path / result
    monkeypatch.syspath_prepend(str(learning))
    monkeypatch.setattr(sys, "argv", ["pilot_table.py", str(learning / record), "--out", str(out), *flags])
    import pilot_table  # in-process: the script's own main, without a second interpreter's imports

    pilot_table.main()
    assert json.loads(out.read_text()) == json.loads((learning / result).read_text())
