"""The study report end to end: a real training multirun, two evaluation multiruns, the report CLI."""

import csv
import itertools
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import tiny_run

from torchrl_robust.evaluation.analysis import (
    MIN_PAIRED_CONDITIONS,
    analyse_study,
    compare_paired,
    run_scores,
)
from torchrl_robust.evaluation.record import SLIM_STATE_KEYS, record_sweep
from torchrl_robust.evaluation.render import render_markdown
from torchrl_robust.evaluation.report import write_report
from torchrl_robust.evaluation.stats import aggregate_intervals, compare_across_seeds
from torchrl_robust.evaluation.study import load_episodes
from torchrl_robust.evaluation.summary import write_summary
from torchrl_robust.evaluation.sweep import EvaluationWarning

ROOT = Path(__file__).resolve().parents[1]
STUDY = Path("docs") / "results" / "hopper-v4-v1"  # the first edition
# each multirun's jobs in its own process, not joblib workers that import torch again, and no sweep figures:
# the launchers and the sweep figures have their own tests (test_evaluation.py); here the report reads sweeps
QUICK = ["hydra/launcher=basic", "hydra.callbacks.summary.plots=false"]
TINY = [*tiny_run(), "logger=csv", *QUICK]


def _run(*args):
    env = {**os.environ, "WANDB_MODE": "disabled"}
    proc = subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    _run("run.py", "-m", "algo=ddpg,ear_ddpg", "seed=0,1", *TINY, f"hydra.sweep.dir={root / 'train'}")
    common = ["grid.episodes=2", "grid.workers=1", f"checkpoint={root / 'train'}", *QUICK]
    _run("run.py", "-m", "+sweep=mass_friction", "grid.masses=[0.5,1.0]", "grid.frictions=[1.0,1.5]",
         *common, f"hydra.sweep.dir={root / 'grid'}")  # fmt: skip
    _run("run.py", "-m", "+sweep=action_perturbation", "grid.perturbations=[none,vertex:0.1]",
         *common, f"hydra.sweep.dir={root / 'actions'}")  # fmt: skip
    before = _listing(root)
    report = ["--train", root / "train", "--grid", root / "grid", "--actions", root / "actions"]
    proc = _run("-m", "torchrl_robust.evaluation.report", *map(str, report), "--out", str(root / "report"))
    assert "4 runs scored" in proc.stdout
    # the report only reads its inputs: not one file of the three sweeps was added or rewritten
    assert {k: v for k, v in _listing(root).items() if not k.startswith("report/")} == before
    return root


def _listing(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


@pytest.mark.slow  # trains, evaluates and reports in subprocesses: ~4 min of one core with its fixture
def test_reproduce_script_evaluates_finished_runs_once_and_reports(study, tmp_path):
    """docs/results/hopper-v4-v1/reproduce.sh's eval and report stages on the tiny sweep, run twice."""
    script = ROOT / STUDY / "reproduce.sh"
    env = {
        **os.environ,
        "WANDB_MODE": "disabled",
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        "STUDY": str(study / "train"),
        "EVAL": str(tmp_path / "eval"),
        "REPORT": str(tmp_path / "report"),
        "RECORD": str(tmp_path / "record"),
        # the jobs in this process (not a joblib worker that imports torch again) and no sweep figures:
        # the launcher and the figures have their own tests (test_evaluation.py); the script's logic is here
        "EVAL_OVERRIDES": "grid.masses=[0.5,1.0] grid.frictions=[1.0] grid.episodes=2 "
        "grid.perturbations=[none,vertex:0.1] hydra/launcher=basic hydra.callbacks.summary.plots=false",
    }
    # an unfinished run is not evaluated: drop one run's result.json (as if it were still training)
    unfinished = sorted((study / "train").glob("*/result.json"))[-1]
    saved = unfinished.read_text()
    unfinished.unlink()
    try:
        first = subprocess.run(
            ["bash", str(script), "eval"], env=env, capture_output=True, text=True, timeout=900
        )
        assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-3000:]
        jobs = sorted(p.parent.name for p in (tmp_path / "eval" / "mass_friction").glob("*/grid.json"))
        assert len(jobs) == 3 and unfinished.parent.name not in jobs  # named after the runs
    finally:
        unfinished.write_text(saved)
    second = subprocess.run(
        ["bash", str(script), "eval"], env=env, capture_output=True, text=True, timeout=900
    )
    assert second.returncode == 0, second.stderr[-3000:]
    assert second.stdout.count("already evaluated (resume)") == 2 * 3  # both sweeps: only the new run is done
    out = {}
    for stage in ("record", "report"):  # the report reads only the record
        proc = subprocess.run(
            ["bash", str(script), stage], env=env, capture_output=True, text=True, timeout=900
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        out[stage] = proc.stdout
    assert "recorded 4 train job(s)" in out["record"] and "recorded 4 mass_friction job(s)" in out["record"]
    assert len(list((tmp_path / "record" / "mass_friction").glob("*/grid.json"))) == 4
    assert "4 runs scored" in out["report"] and (tmp_path / "report" / "results.md").exists()
    assert json.loads((tmp_path / "report" / "results.json").read_text())["sweeps"]["training"] == str(
        tmp_path / "record" / "train"
    )


def test_record_is_small_additive_and_reevaluates_to_the_same_returns(study, tmp_path):
    """A recorded run has no buffer, a slim checkpoint, and re-evaluates to the original's returns."""
    record = tmp_path / "record"
    (record / "train" / "algo-old__seed-9").mkdir(parents=True)  # recorded earlier, not in the sweep
    unfinished = sorted((study / "train").glob("*/result.json"))[0]
    saved = unfinished.read_text()
    unfinished.unlink()
    try:
        jobs = record_sweep(study / "train", record / "train", training=True)
    finally:
        unfinished.write_text(saved)
    assert len(jobs) == 3 and unfinished.parent.name not in jobs  # only finished runs
    assert (record / "train" / "algo-old__seed-9").is_dir()  # recording adds, never removes
    assert record_sweep(study / "grid", record / "grid", training=False) == [
        p.parent.name for p in sorted((study / "grid").glob("*/grid.json"))
    ]
    # a later rerun of an evaluation job with other overrides and nothing new (its grid.json unchanged)
    # leaves the record's overrides; one whose grid.json changed replaces them
    grid_job = sorted((study / "grid").glob("*/grid.json"))[0].parent
    overrides = grid_job / ".hydra" / "overrides.yaml"
    recorded_overrides = record / "grid" / grid_job.name / ".hydra" / "overrides.yaml"
    saved_overrides, saved_grid = overrides.read_text(), (grid_job / "grid.json").read_text()
    try:
        overrides.write_text(saved_overrides + "- grid.workers=7\n")
        assert record_sweep(study / "grid", record / "grid", training=False) == []
        assert recorded_overrides.read_text() == saved_overrides
        (grid_job / "grid.json").write_text(saved_grid.replace("{", "{ ", 1))  # same JSON, other bytes
        assert record_sweep(study / "grid", record / "grid", training=False) == [grid_job.name]
        assert recorded_overrides.read_text().endswith("- grid.workers=7\n")
    finally:
        overrides.write_text(saved_overrides)
        (grid_job / "grid.json").write_text(saved_grid)
    run = record / "train" / jobs[0]
    assert not list(run.rglob("buffer")) and (run / "metrics.csv").exists()
    (state_file,) = run.glob("checkpoints/checkpoint-*/state.pt")
    state = torch.load(state_file, weights_only=True)
    assert set(state) <= set(SLIM_STATE_KEYS) and {"actor", "critic", "run_state"} <= set(state)
    original = next(p for p in (study / "train" / jobs[0] / "checkpoints").glob("checkpoint-*"))
    assert state_file.stat().st_size < (original / "state.pt").stat().st_size  # no optimisers
    # the recorded weights, evaluated again on the study's grid, give the original episodes
    again_dir = tmp_path / "again"
    grid = ["grid.masses=[0.5,1.0]", "grid.frictions=[1.0,1.5]", "grid.episodes=2", "grid.workers=1"]
    _run("run.py", "-m", "+sweep=mass_friction", *grid, f"checkpoint={run}", f"hydra.sweep.dir={again_dir}")
    again = {(r["label"], r["mass"], r["friction"]): r["returns"] for r in load_episodes(again_dir)}
    before = {
        (r["label"], r["mass"], r["friction"]): r["returns"]
        for r in load_episodes(study / "grid")
        if Path(r["run_dir"]).name == jobs[0]
    }
    assert again.keys() == before.keys() and len(again) == 4
    for key, returns in again.items():
        assert returns == pytest.approx(before[key], rel=1e-5), key


def test_report_scores_every_run_from_its_episodes(study):
    results = json.loads((study / "report" / "results.json").read_text())
    assert sorted(results["scores"]) == [f"{a}|seed={s}" for a in ("DDPG", "EAR-DDPG") for s in (0, 1)]
    # recompute one run's scores from its grid.json, independently of the report code
    (grid_job,) = [p.parent for p in (study / "grid").glob("*/grid.json")]
    runs = json.loads((grid_job / "grid.json").read_text())["runs"]
    ear0 = next(r for r in runs if r["run"]["algo"] == "ear_ddpg" and r["run"]["seed"] == 0)
    means = {(c["mass"], c["friction"]): sum(c["returns"]) / 2 for c in ear0["rows"]}
    score = results["scores"]["EAR-DDPG|seed=0"]
    assert score["grid_mean"] == pytest.approx(sum(means.values()) / 4)
    assert score["worst_cell"] == pytest.approx(min(means.values()))
    assert score["mass_mean"] == pytest.approx((means[(0.5, 1.0)] + means[(1.0, 1.0)]) / 2)
    # nominal and attacked come from the action-perturbation sweep
    (actions_job,) = [p.parent for p in (study / "actions").glob("*/grid.json")]
    runs = json.loads((actions_job / "grid.json").read_text())["runs"]
    cells = next(r for r in runs if r["run"]["algo"] == "ear_ddpg" and r["run"]["seed"] == 0)["rows"]
    by_kind = {c["kind"]: sum(c["returns"]) / 2 for c in cells}
    assert score["nominal"] == pytest.approx(by_kind["none"])
    assert score["attacked"] == pytest.approx(by_kind["vertex"])  # vertex:0.1 = the training α
    # each run's calibration and attack checks: the action sweep's run info, in the runs table
    info = next(r for r in runs if r["run"]["algo"] == "ear_ddpg" and r["run"]["seed"] == 0)["run"]
    checks = results["run_checks"]["EAR-DDPG|seed=0"]
    assert len(results["run_checks"]) == 4 and checks == {k: info[k] for k in checks}
    assert info["attack_drop"] == pytest.approx(by_kind["none"] - by_kind["vertex"], rel=1e-4, abs=1e-3)
    (row,) = [
        ln
        for ln in (study / "report" / "results.md").read_text().splitlines()
        if ln.startswith("| EAR-DDPG | 0 |")
    ]
    assert row.endswith(
        f"| {info['q_bias']:+.2f} | {info['q_bias_ratio']:.2f} | {info['attack_drop']:+.0f} | exhaustive |"
    )


def test_report_comparisons_tables_and_plots(study):
    out = study / "report"
    results = json.loads((out / "results.json").read_text())
    assert len(results["across_seeds"]) == 5  # EAR-DDPG − DDPG on each score
    assert {(c["n_first"], c["n_second"]) for c in results["across_seeds"]} == {(2, 2)}
    conditions = {c["conditions_of"]: c["conditions"] for c in results["paired"]}
    assert conditions == {"mass × friction grid": 4 * 2, "vertex attacks": 1 * 2}
    assert set(results["timing"]) == {"DDPG", "EAR-DDPG"}
    # the gait columns: length × return per step gives back the nominal return
    assert len(results["nominal_gait"]) == 4
    for key, g in results["nominal_gait"].items():
        assert 1 <= g["episode_length"] <= 1000
        nominal = results["scores"][key]["nominal"]
        assert g["episode_length"] * g["return_per_step"] == pytest.approx(nominal, rel=1e-6)
    md = (out / "results.md").read_text()
    for heading in ("Training cost", "Robustness scores", "Return against body mass", "Action perturbations"):
        assert heading in md
    verdicts = sum(md.count(f"| {v}") for v in ("not significant", "**significant**", "no verdict ("))
    assert verdicts == len(results["across_seeds"])  # a verdict across seeds only
    # the paired conditions are repeated measurements of the same runs: a reading of the interval, no verdict
    readings = md.count("| excludes 0 (these runs) |") + md.count("| covers 0 |") + md.count("| no reading (")
    assert readings == len(results["paired"]) and "not that the algorithms do" in md
    for name in ("summary_training.csv", "summary_mass_friction.csv", "summary_action_perturbation.csv",
                 "heatmaps.png", "mass_curves.png", "learning_curves.png"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name


def test_across_seeds_interval_and_verdict():
    clear = compare_across_seeds([100.0, 110.0, 120.0, 130.0], [10.0, 20.0, 30.0, 40.0])
    assert clear["difference"] == pytest.approx(90.0) and clear["significant"]
    assert clear["p_permutation"] == pytest.approx(2 / 70)  # only the observed split and its mirror
    assert 60.0 <= clear["ci_low"] < 90.0 < clear["ci_high"] <= 120.0
    # 3 vs 3 runs: even a clean separation cannot reach p <= 0.05, and the verdict says why
    three = compare_across_seeds([100.0, 110.0, 120.0], [10.0, 20.0, 30.0])
    assert three["p_permutation"] == pytest.approx(0.1) and three["min_p"] == pytest.approx(0.1)
    assert three["significant"] is False
    noisy = compare_across_seeds([0.0, 100.0, 50.0, 70.0], [40.0, 60.0, 20.0, 90.0])
    assert (
        not noisy["significant"] and noisy["ci_low"] < 0 < noisy["ci_high"] and noisy["p_permutation"] > 0.5
    )
    assert compare_across_seeds([5.0], [1.0, 2.0])["significant"] is None


def test_paired_comparison_uses_only_shared_conditions():
    def row(label, seed, mass, returns):
        return {"label": label, "seed": seed, "kind": "none", "mass": mass, "friction": 1.0, "level": 0.0,
                "returns": returns, "episode_seeds": [7, 8]}  # fmt: skip

    rows = [
        row("A", 0, 1.0, [10.0, 20.0]),
        row("A", 1, 1.0, [14.0, 24.0]),
        row("B", 0, 1.0, [7.0, 17.0]),
        row("A", 0, 2.0, [0.0, 0.0]),
        row("A", 1, 2.0, [1.0, 1.0]),
    ]  # fmt: skip  (mass 2.0 has no B: not a shared condition)
    c = compare_paired(rows, "A", "B")
    assert c["conditions"] == 2
    assert c["difference"] == pytest.approx(5.0)  # A's mean over its runs (12, 22) minus B (7, 17)
    assert c["probability_of_improvement"] == 1.0
    assert c["unit"] == "cell × episode seed" and c["significant"] is None  # 2 conditions: no verdict
    assert run_scores([r for r in rows if r["label"] == "A"])[("A", 0)]["worst_cell"] == 0.0
    # scores are compared across algorithms: B without mass 2.0 would have a grid_mean of other cells
    with pytest.raises(ValueError, match=r"B seed 0 lacks 1 of the sweep's 2 cells \(mass 2, friction 1"):
        run_scores(rows)


def test_cells_without_episodes_are_scored_from_their_means_and_paired_per_cell():
    """A record rebuilt from cell means (no episodes' returns): same scores, cells as the paired unit."""

    def row(label, seed, mass, mean, returns=None):
        seeds = None if returns is None else [7, 8]
        return {"label": label, "seed": seed, "kind": "none", "mass": mass, "friction": 1.0, "level": 0.0,
                "return_mean": mean, "returns": returns, "episode_seeds": seeds}  # fmt: skip

    masses = [0.1 * i for i in range(1, MIN_PAIRED_CONDITIONS + 1)]
    rows = [row("A", 0, m, 10.0 + m) for m in masses] + [row("B", 0, m, 4.0 + m) for m in masses]
    assert run_scores(rows)[("A", 0)]["worst_cell"] == pytest.approx(10.1)
    c = compare_paired(rows, "A", "B")
    assert (c["unit"], c["conditions"]) == ("cell", MIN_PAIRED_CONDITIONS)
    assert c["difference"] == pytest.approx(6.0) and c["significant"]
    # one run that kept its episodes does not switch the others to episode pairs
    mixed = [*rows, *(row("A", 1, m, 30.0, returns=[20.0, 40.0]) for m in masses)]
    assert compare_paired(mixed, "A", "B")["unit"] == "cell"
    # too few shared conditions: the difference and interval, but no verdict
    few = compare_paired(rows[:2] + rows[MIN_PAIRED_CONDITIONS : MIN_PAIRED_CONDITIONS + 2], "A", "B")
    assert few["conditions"] == 2 and few["significant"] is None


def test_permutation_p_is_the_share_of_splits_as_far_from_zero():
    """Exact: every split of the pooled runs, counted independently of SciPy (unequal sizes too)."""
    first, second = [3.0, 9.0, 4.0, 12.0, 7.0], [1.0, 6.0, 2.0]
    pooled, observed = first + second, abs(sum(first) / 5 - sum(second) / 3)
    splits = list(itertools.combinations(range(8), 5))
    far = 0
    for idx in splits:
        a = [pooled[i] for i in idx]
        b = [pooled[i] for i in range(8) if i not in idx]
        far += abs(sum(a) / 5 - sum(b) / 3) >= observed - 1e-9
    out = compare_across_seeds(first, second)
    assert out["exact"] and out["p_permutation"] == pytest.approx(far / len(splits))
    assert out["min_p"] == pytest.approx(1 / len(splits))  # unequal sizes: no mirror split
    # past max_permutations the p-value is a Monte-Carlo estimate of the same share, reproducible by seed
    first, second = [0.0, 3.0, 5.0, 9.0, 11.0, 4.0, 8.0], [2.0, 1.0, 4.0, 6.0, 3.0, 5.0, 0.0]
    exact = compare_across_seeds(first, second)  # 3432 splits
    drawn = compare_across_seeds(first, second, max_permutations=2000)
    assert exact["exact"] and not drawn["exact"] and 0.1 < exact["p_permutation"] < 0.9
    assert drawn["p_permutation"] == pytest.approx(exact["p_permutation"], abs=0.04)  # ~4 standard errors
    assert drawn == compare_across_seeds(first, second, max_permutations=2000)
    assert drawn["min_p"] == pytest.approx(1 / 2001)


def test_bootstrap_interval_is_seeded_and_one_run_gives_none():
    first, second = [100.0, 140.0, 90.0, 160.0], [80.0, 20.0, 70.0]
    out = compare_across_seeds(first, second, seed=3)
    assert out == compare_across_seeds(first, second, seed=3)  # the same seed, the same interval
    other = compare_across_seeds(first, second, seed=4)
    assert (other["ci_low"], other["ci_high"]) != (out["ci_low"], out["ci_high"])  # and it does resample
    assert other["p_permutation"] == out["p_permutation"]  # exact: no draws
    # percentile bootstrap of mean(first) − mean(second): inside the extreme resamples' range
    assert 90.0 - 80.0 <= out["ci_low"] < out["difference"] < out["ci_high"] <= 160.0 - 20.0
    one = compare_across_seeds([5.0], [1.0, 2.0])
    assert one["significant"] is None and math.isnan(one["ci_low"]) and math.isnan(one["p_permutation"])
    with pytest.raises(ValueError, match="runs on both sides, got 0 and 2"):
        compare_across_seeds([], [1.0, 2.0])


def test_render_fills_the_template_and_shows_one_run_comparisons_as_dashes():
    def row(label, seed, mass, ret):
        return {"label": label, "seed": seed, "alpha": 0.1, "kind": "none", "mass": mass, "friction": 1.0,
                "level": 0.0, "returns": [ret, ret + 2.0], "episode_seeds": [7, 8]}  # fmt: skip

    rows = [row("EAR-DDPG", s, m, 100.0 + s + m) for s in (0, 1) for m in (0.5, 1.0)]
    rows += [row("DDPG", 0, m, 50.0 + m) for m in (0.5, 1.0)]
    analysis = analyse_study([], rows)
    md = render_markdown(analysis, "Before.\n\n$across_seeds\n\n$$5 after.\n")
    lines = md.splitlines()
    assert lines[2] == "Before." and lines[-1] == "$5 after."  # $$ is a literal dollar
    (grid_mean,) = [ln for ln in lines if "| grid_mean |" in ln]
    assert grid_mean.endswith("| 2 vs 1 | – | no verdict (1 run) |") and "| – |" in grid_mean
    assert "Training cost" not in md and "## Runs" not in md  # no training runs: no empty tables
    with pytest.raises(ValueError, match=r"names \$scorse, which is not a section"):
        render_markdown(analysis, "$scorse")


def test_report_refuses_to_write_into_its_inputs(tmp_path):
    with pytest.raises(ValueError, match="is the mass_friction sweep it reads"):
        write_report(tmp_path / "train", tmp_path, tmp_path)


EAR_1 = "algo-ear_ddpg__seed-1"  # the job of EAR-DDPG seed 1 in the first edition's record
NAMED = rf"EAR-DDPG seed 1 \([^)]*{EAR_1}, job {EAR_1}\)"  # how an error names that run
CELL = r"mass 1\.5, friction 1, none"


def _record_with(tmp_path: Path, edit) -> Path:
    """A copy of the first edition's mass × friction record, ``edit`` applied to one EAR-DDPG seed 1 cell.

    ``edit`` gets the cell at mass 1.5, friction 1 and returns its replacement (``None``: no such cell).
    """
    sweep = tmp_path / "mass_friction"
    shutil.copytree(ROOT / STUDY / "record" / "mass_friction", sweep)
    path = sweep / EAR_1 / "grid.json"
    grid = json.loads(path.read_text())
    (run,) = grid["runs"]
    rows = [edit(r) if (r["mass"], r["friction"]) == (1.5, 1.0) else r for r in run["rows"]]
    run["rows"] = [r for r in rows if r is not None]
    path.write_text(json.dumps(grid))
    return sweep


def test_a_run_without_some_cell_is_an_error_naming_the_run_and_the_cell(tmp_path):
    """It was averaged over fewer cells, and its algorithm's mean at that cell over fewer runs, silently."""
    record, out = ROOT / STUDY / "record", tmp_path / "report"
    grid = _record_with(tmp_path, lambda row: None)
    lacks = rf"lacks 1 of the sweep's 55 cells \({CELL}\)"
    with pytest.raises(ValueError, match=rf"^the mass × friction sweep: {NAMED} {lacks}"):
        write_report(record / "train", grid, out, actions_dir=record / "action_perturbation", plots=False)
    assert not out.exists()  # refused before anything is written
    # nor may a run be missing from one sweep: each of its cells is a cell it lacks
    actions = tmp_path / "action_perturbation"
    shutil.copytree(record / "action_perturbation", actions)
    shutil.rmtree(actions / "algo-ddpg__seed-2")
    with pytest.raises(ValueError, match=r"^the action-perturbation sweep: DDPG seed 2 .* lacks 9 of the"):
        write_report(record / "train", record / "mass_friction", out, actions_dir=actions, plots=False)
    # the sweep's own summary (and so its plots) leaves the run out of every cell's mean and says so
    with pytest.warns(EvaluationWarning, match=rf"{EAR_1} {lacks}"):
        summary = write_summary(grid)
    assert summary["failed_jobs"] == []
    assert [(e["job"], e["status"]) for e in summary["excluded_runs"]] == [(EAR_1, "partial")]
    ear = [a for a in summary["by_algorithm"] if a["label"] == "EAR-DDPG"]
    assert len(ear) == 55 and {a["seeds"] for a in ear} == {4}  # seeds 0, 2, 3, 4 at every cell
    with open(grid / "summary.csv", newline="") as f:
        partial = [r for r in csv.DictReader(f) if r["job"] == EAR_1]
    assert len(partial) == 54 and {r["status"] for r in partial} == {"partial"}
    assert re.match(rf"partial: {lacks}, which other runs have", partial[0]["error"])


def test_a_nan_return_is_refused_naming_the_run_and_the_cell(tmp_path):
    record = ROOT / STUDY / "record"
    grid = _record_with(tmp_path, lambda row: {**row, "return_mean": math.nan})
    with pytest.raises(ValueError, match=rf"{NAMED} has a mean return of nan in the cell {CELL}"):
        write_report(record / "train", grid, tmp_path / "report", actions_dir=record / "action_perturbation")
    # rliable's own refusal names the entry, for callers of the statistics with no runs to name
    with pytest.raises(ValueError, match=r"scores\['a'\]\[1\]\[0\] \(run 1, task 0 of a 2 × 2 matrix\)"):
        aggregate_intervals({"a": [[1.0, 2.0], [math.nan, 3.0]]}, reps=10)


def test_committed_study_report_is_what_its_record_gives(tmp_path, monkeypatch):
    """The first edition's results.{md,json} are the report of the record next to them, in its template."""
    monkeypatch.chdir(ROOT)  # the committed results.json names the record by its relative path
    record = STUDY / "record"
    payload = write_report(
        record / "train", record / "mass_friction", tmp_path, actions_dir=record / "action_perturbation",
        template=STUDY / "results.template.md", plots=False,
    )  # fmt: skip
    assert (tmp_path / "results.md").read_text() == (STUDY / "results.md").read_text()
    committed = json.loads((STUDY / "results.json").read_text())
    assert json.loads(json.dumps({**payload, "plots": committed["plots"]}, default=float)) == committed
    for name in ("summary_training.csv", "summary_mass_friction.csv", "summary_action_perturbation.csv"):
        assert (tmp_path / name).read_text() == (STUDY / name).read_text(), name


def _study_rows(rng, means, seeds=range(6), cells=((0.5, 1.0), (1.0, 1.0), (1.5, 1.0), (1.0, 1.5))):
    """A synthetic second-edition study: per label, per seed, grid rows and action rows (with lengths)."""
    episodes, actions = [], []
    for label, mean in means.items():
        for s in seeds:
            base = mean + rng.normal(0, 60)
            run = {"label": label, "seed": s, "alpha": 0.1, "episode_seeds": [7, 8]}
            for m, f in cells:
                returns = list(base - 100 * abs(m - 1) + rng.normal(0, 5, 2))
                episodes.append(
                    {**run, "kind": "none", "mass": m, "friction": f, "level": 0.0, "returns": returns}
                )
            hops = s % 2 == 0 and label != "C"  # C always stands; A and B hop on even seeds, fall on odd
            lengths = [200, 300] if s % 2 and label != "C" else [1000, 1000]
            checks = {"q_bias_ratio": 1.0 + s, "attack_drop": 10.0 * s, "judge_attack_drop": 20.0 * s}
            nominal = {**run, **checks, "mass": 1.0, "friction": 1.0}
            per_step = 3.0 if hops else 1.0
            actions.append({**nominal, "kind": "none", "level": 0.0, "lengths": lengths,
                            "returns": [per_step * n for n in lengths]})  # fmt: skip
            actions.append(
                {**nominal, "kind": "judge_vertex", "level": 0.1, "returns": [base - 300, base - 310]}
            )
    return episodes, actions


def test_planned_comparisons_are_holm_corrected_with_effect_sizes_and_power():
    import numpy as np
    from scipy import stats as sps

    from torchrl_robust.evaluation.report import _pair

    rng = np.random.default_rng(0)
    episodes, actions = _study_rows(rng, {"A": 1500.0, "B": 1000.0, "C": 1450.0})
    pairs = [("A", "B"), ("A", "C"), ("C", "B")]
    analysis = analyse_study([], episodes, actions, comparisons=pairs, reps=400)
    grid = [c for c in analysis.comparisons if c["metric"] == "grid_mean"]
    assert [(c["first"], c["second"]) for c in grid] == pairs and {c["family"] for c in grid} == {3}
    raw = np.array([c["p_permutation"] for c in grid])
    order = np.argsort(raw)  # Holm by hand: 3p, 2p, p in rising order, kept monotone
    expected = np.maximum.accumulate(np.minimum(1, raw[order] * np.array([3, 2, 1])))
    assert [grid[i]["p_holm"] for i in order] == pytest.approx(list(expected))
    assert all(c["p_holm"] >= c["p_permutation"] for c in grid)
    # and Holm over every pair on every score: one family of len(pairs) x len(scores) tests, by hand
    every = analysis.comparisons
    assert len(every) == len(pairs) * len({c["metric"] for c in every})
    raw_all = np.array([c["p_permutation"] for c in every])
    order = np.argsort(raw_all, kind="stable")
    steps = np.arange(len(every), 0, -1)
    expected_all = np.maximum.accumulate(np.minimum(1, raw_all[order] * steps))
    assert [every[i]["p_holm_all_scores"] for i in order] == pytest.approx(list(expected_all))
    assert all(c["p_holm_all_scores"] >= c["p_holm"] for c in every)
    by_pair = {(c["first"], c["second"]): c for c in grid}
    assert by_pair[("A", "B")]["significant_holm"] and by_pair[("A", "B")]["g"] > 2  # 500 apart, SD 60
    assert by_pair[("A", "C")]["g_ci_low"] < by_pair[("A", "C")]["g"] < by_pair[("A", "C")]["g_ci_high"]
    for c in grid:  # the Holm strictest step needs a larger difference than p <= 0.05
        assert 0 < c["detectable"] < c["detectable_holm"]
    assert "judge_attacked" in analysis.metrics  # the judge's attack is a score of its own
    # rliable IQM over each label's runs x cells: the interquartile mean of its 6 x 4 cell means
    a = np.array(
        [[sum(r["returns"]) / 2 for r in episodes if r["label"] == "A" and r["seed"] == s] for s in range(6)]
    )
    assert analysis.aggregates["A"]["iqm"] == pytest.approx(sps.trim_mean(a.ravel(), 0.25))
    assert analysis.aggregates["A"]["tasks"] == 4 and analysis.profiles["cells"] == 4
    assert analysis.profiles["A"]["fraction"][0] == 1.0  # every score is above tau = 0
    md = render_markdown(analysis, "$comparisons\n\n$aggregates\n\n$gait\n")
    gait = md.split("## Gait")[1]
    counts = {ln.split(" | ")[0][2:]: ln.split(" | ")[2:5] for ln in gait.splitlines() if ln.startswith("| ")}
    assert counts["A"] == counts["B"] == ["3", "0", "3"] and counts["C"] == [
        "0",
        "6",
        "0",
    ]  # hops/stands/falls
    assert "Holm-corrected" in md and "IQM" in md and "Holm p (all scores)" in md
    # an interval that disagrees with its test is marked, and the note says which one the verdict follows
    from torchrl_robust.evaluation.render import _disagrees

    marked = [c for c in analysis.comparisons if _disagrees(c)]
    assert md.count(" †") == len(marked) + (1 if marked else 0)
    odd = {
        **grid[0],
        "ci_low": 5.0,
        "ci_high": 50.0,
        "p_permutation": 0.087,
    }  # the second edition's worst cell
    assert _disagrees(odd) and not _disagrees({**odd, "p_permutation": 0.01})
    assert not _disagrees({**odd, "ci_low": -5.0}) and _disagrees(
        {**odd, "ci_low": -5.0, "p_permutation": 0.01}
    )
    # a planned pair without runs yet still counts in the family: the corrections never get laxer
    partial = analyse_study([], episodes, actions, comparisons=[*pairs, ("A", "D")], reps=50)
    partial_grid = [c for c in partial.comparisons if c["metric"] == "grid_mean"]
    assert len(partial_grid) == 3 and {c["family"] for c in partial_grid} == {4}
    assert all(c["p_holm"] >= g["p_holm"] for c, g in zip(partial_grid, grid))
    assert "without runs on both sides yet (in the family as p = 1): A − D." in render_markdown(
        partial, "$comparisons"
    )
    # a study part way through, no pair with runs on both sides yet (one arm trained): named, not dropped
    waiting = analyse_study([], episodes, actions, comparisons=[("A", "D"), ("E", "B")], reps=50)
    assert waiting.comparisons == []
    md = render_markdown(waiting, "$comparisons")
    assert "Planned, without runs on both sides yet: A − D, E − B." in md
    parser = __import__("argparse").ArgumentParser()
    assert _pair(parser, "EAR-DDPG:AR-DDPG (1:1)") == ("EAR-DDPG", "AR-DDPG (1:1)")
    assert _pair(parser, "AR-DDPG (1:1):DDPG") == ("AR-DDPG (1:1)", "DDPG")


def test_planned_comparisons_size_a_bigger_study_from_their_spread():
    """--budget-targets: each pair's runs a side for each target, inverse of its detectable difference."""
    import numpy as np

    from torchrl_robust.evaluation.report import main as report_main
    from torchrl_robust.evaluation.stats import detectable_difference, permutation_min_runs

    episodes, actions = _study_rows(np.random.default_rng(1), {"A": 1500.0, "B": 1400.0, "C": 1450.0})
    # C keeps one run: no spread to size from; A - Z has no runs yet and still counts in Holm's family of 3
    episodes, actions = (
        [r for r in rows if r["label"] != "C" or r["seed"] == 0] for rows in (episodes, actions)
    )
    pairs = [("A", "B"), ("C", "B"), ("A", "Z")]
    targets = (t for t in (25.0, 100.0, 5000.0))  # a generator is read once, checked and used alike
    analysis = analyse_study([], episodes, actions, comparisons=pairs, reps=50, budget_targets=targets)
    grid = {(c["first"], c["second"]): c for c in analysis.comparisons if c["metric"] == "grid_mean"}
    assert grid[("C", "B")]["runs_needed"] == []
    small, large, huge = grid[("A", "B")]["runs_needed"]
    sd = grid[("A", "B")]["pooled_sd"]
    assert [t["difference"] for t in (small, large, huge)] == [25.0, 100.0, 5000.0]
    for t in (small, large):  # the fewest runs that detect it: one fewer would not
        for n, level in ((t["runs"], 0.05), (t["runs_holm"], 0.05 / 3)):
            assert detectable_difference(sd, n, alpha=level) <= t["difference"]
            assert detectable_difference(sd, n - 1, alpha=level) > t["difference"]
    assert small["runs"] > large["runs"]
    # 50x the SD: a t test needs 2 a side, the permutation test cannot pass below 4 (Holm's 0.05 / 3: 5)
    assert (
        (huge["runs"], huge["runs_holm"])
        == (permutation_min_runs(0.05), permutation_min_runs(0.05 / 3))
        == (4, 5)
    )
    md = render_markdown(analysis, "$comparisons")
    budget = md.split("What a bigger budget buys")[1]
    assert "runs a side for 25 (Holm)" in budget and "p ≤ 0.05 / 3" in budget and "C − B" not in budget
    assert f"| {small['runs']} ({small['runs_holm']}) |" in budget
    unsized = analyse_study([], episodes, actions, comparisons=pairs, reps=50)
    assert "bigger budget" not in render_markdown(unsized, "$comparisons")
    with pytest.raises(ValueError, match=r"got \[-5\.0\]"):
        analyse_study([], episodes, actions, comparisons=pairs, reps=50, budget_targets=[100, -5.0])
    with pytest.raises(SystemExit):  # the CLI refuses it before reading anything
        report_main(["--train", ".", "--grid", ".", "--out", "x", "--budget-targets", "0"])


def test_same_vm_cost_pairs_each_case_with_its_reference_round_by_round():
    """The benchmark's ratio is per round (a slow round cancels), at the same S, beside the runs' own."""
    bench = {"rows": [
        {"case": "ar_1_extra@64-64/s2", "label": "AR-DDPG (1:1)", "seeds": 2, "rounds": [10.0, 20.0]},
        {"case": "ear@64-64/s2", "label": "EAR-DDPG", "seeds": 2, "rounds": [12.0, 22.0]},
        {"case": "ear@64-64/s1", "label": "EAR-DDPG", "seeds": 1, "rounds": [8.0, 9.0]},
        {"case": "floor@64-64", "label": None, "seeds": 1, "rounds": [3.0, 3.0]},
    ]}  # fmt: skip
    row = {"label": "DDPG", "seed": 0, "kind": "none", "mass": 1.0, "friction": 1.0, "level": 0.0,
           "alpha": 0.1, "returns": [10.0, 12.0], "episode_seeds": [7, 8]}  # fmt: skip
    analysis = analyse_study([], [row], cost_benchmark=bench)
    by = {(c["label"], c["seeds"]): c for c in analysis.same_vm_cost}
    assert set(by) == {("AR-DDPG (1:1)", 2), ("EAR-DDPG", 2), ("EAR-DDPG", 1)}  # the floor has no label
    # per-round ratios 1.2 and 1.1: their median, not the ratio of the medians (17 / 15)
    assert by["EAR-DDPG", 2]["ratio_median"] == pytest.approx(1.15)
    assert by["EAR-DDPG", 1]["ratio_median"] is None  # no reference case at S = 1
    md = render_markdown(analysis, "$training_cost")
    assert "| EAR-DDPG | 2 | 17.00 | 8.50 | 1.15 (1.10–1.20) |" in md
    assert "| EAR-DDPG | 1 | 8.50 | 8.50 | – |" in md
    assert "The runs above" not in md  # no training runs: the one-machine table stands alone
    assert "same_vm_cost" in analysis.to_json() and "same_vm_cost" not in analyse_study([], [row]).to_json()
    # a benchmark written before train_speed.py labelled its cases cannot be paired with the runs
    old = json.loads((ROOT / "benchmarks" / "results_study_jobs_hopper_cpu.json").read_text())
    with pytest.raises(ValueError, match=r"have no 'label'.*measure again"):
        analyse_study([], [row], cost_benchmark=old)
    short = {"rows": [*bench["rows"][:1], {**bench["rows"][1], "rounds": [12.0]}]}
    with pytest.raises(ValueError, match="ran 1 rounds and AR-DDPG \\(1:1\\) 2"):
        analyse_study([], [row], cost_benchmark=short)


def test_the_third_editions_readings_equivalence_hoppers_only_and_the_runs_cost():
    """analyse_study's TOST at a margin fixed in advance, the planned pairs over hopping runs only (the same
    family), the runs' own cost ratio and Holm over the primary scores named in advance: each only when
    asked, so earlier reports' JSON keeps its keys."""
    import numpy as np

    from torchrl_robust.evaluation.stats import equivalence_test, ratio_of_medians

    episodes, actions = _study_rows(np.random.default_rng(3), {"A": 1500.0, "B": 1490.0, "C": 900.0})
    pairs = [("A", "B"), ("A", "C")]
    training = [{"label": lb, "seed": s, "sec_per_1k_steps": t * (1 + 0.01 * s)}
                for lb, t in (("A", 30.0), ("B", 20.0)) for s in range(6)]  # fmt: skip
    third = {
        "equivalence_margin": 300.0,
        "by_gait": True,
        "runs_cost": True,
        "subject": "A",
        "reference": "B",
    }
    analysis = analyse_study(training, episodes, actions, comparisons=pairs, reps=50, **third)
    every = {(r["first"], r["second"], r["metric"], r["runs"]): r for r in analysis.equivalence}
    assert {m for *_, m, _ in every} == {"grid_mean", "worst_cell"}  # the scores the claim names
    scores = analysis.scores
    for (first, second, metric, runs), row in every.items():
        keep = [k for k in scores if runs == "all" or analysis.gait[k]["gait"] == "hops"]
        a = [scores[k][metric] for k in sorted(keep) if k[0] == first]
        b = [scores[k][metric] for k in sorted(keep) if k[0] == second]
        assert row == {"first": first, "second": second, "metric": metric, "runs": runs,
                       **equivalence_test(a, b, 300.0)}  # fmt: skip
    # 10 apart at SD 60 is equivalent within ±300; 600 apart is not
    assert every[("A", "B", "grid_mean", "all")]["equivalent"] is True
    assert every[("A", "C", "grid_mean", "all")]["equivalent"] is False
    # hoppers only: A and B hop on even seeds (3 runs each), C never hops, so A - C has no hopper rows
    hoppers = analysis.comparisons_hoppers
    assert {(c["first"], c["second"]) for c in hoppers} == {("A", "B")}
    assert {c["n_first"] for c in hoppers} == {3} and {c["family"] for c in hoppers} == {2}
    assert ("A", "C", "grid_mean", "hoppers") not in every
    # per planned pair with timed runs on both sides (C has no training rows here)
    assert analysis.runs_cost == [{"first": "A", "second": "B", **ratio_of_medians(
        [r["sec_per_1k_steps"] for r in training if r["label"] == "A"],
        [r["sec_per_1k_steps"] for r in training if r["label"] == "B"])}]  # fmt: skip
    assert analysis.runs_cost[0]["ratio"] == pytest.approx(1.5)
    out = analysis.to_json()
    assert {"equivalence", "comparisons_hoppers", "runs_cost"} <= set(out)
    # the sections: the verdicts by their interval, the hoppers' family, the cost line
    from torchrl_robust.evaluation import render

    md = render._equivalence(analysis)
    ab = every[("A", "B", "grid_mean", "all")]
    assert f"| A − B | grid_mean | all | 6 vs 6 | {ab['difference']:+.0f} [{ab['ci90_low']:+.0f}, " in md
    assert md.count("**equivalent** within ±300") == sum(r["equivalent"] for r in analysis.equivalence)
    assert md.count("| not shown |") == sum(not r["equivalent"] for r in analysis.equivalence)
    hop = render._comparisons_hoppers(analysis)
    assert (
        "hopping runs only" in hop
        and "without hoppers on both sides yet (in the family as p = 1): A − C" in hop
    )
    assert "What a bigger budget buys" not in hop
    assert f"A / B, the ratio of the runs' median s / 1k steps: {analysis.runs_cost[0]['ratio']:.2f} [" in (
        render._training_cost(analysis)
    )
    plain = analyse_study(training, episodes, actions, comparisons=pairs, reps=50).to_json()
    assert not {"equivalence", "comparisons_hoppers", "runs_cost"} & set(plain)
    # the primary family named in advance: Holm over the pairs on those scores only, by hand
    primary = ["grid_mean", "worst_cell", "judge_attacked"]
    named = analyse_study([], episodes, actions, comparisons=pairs, reps=50, primary_scores=primary)
    rows = named.comparisons
    family = [c for c in rows if c["metric"] in primary]
    assert len(family) == len(pairs) * len(primary) and all(c["primary"] for c in family)
    raw = np.array([c["p_permutation"] for c in family])
    order = np.argsort(raw, kind="stable")
    expected = np.maximum.accumulate(np.minimum(1, raw[order] * np.arange(len(family), 0, -1)))
    assert [family[i]["p_holm_primary"] for i in order] == pytest.approx(list(expected))
    secondary = [c for c in rows if c["metric"] not in primary]
    assert secondary and all(not c["primary"] and math.isnan(c["p_holm_primary"]) for c in secondary)
    # the power of the verdict's family: its strictest step is 0.05 / 6, stricter than per score's 0.05 / 2
    from torchrl_robust.evaluation.stats import detectable_difference

    for c in family:
        level = 0.05 / len(family)
        expected = detectable_difference(c["pooled_sd"], c["n_first"], c["n_second"], alpha=level)
        assert c["detectable_holm_primary"] == pytest.approx(expected) and expected > c["detectable_holm"]
    sized = analyse_study([], episodes, actions, comparisons=pairs, reps=50, primary_scores=primary,
                          budget_targets=[100.0])  # fmt: skip
    budget = render._comparisons(sized).split("What a bigger budget buys")[1]
    assert "p ≤ 0.05 / 6" in budget and "| A − B | nominal |" not in budget  # the verdicts' family only
    # the other columns are the ones an unnamed family gets
    plain_rows = analyse_study([], episodes, actions, comparisons=pairs, reps=50).comparisons
    for c, d in zip(rows, plain_rows, strict=True):
        assert {
            k: v for k, v in c.items() if k not in ("primary", "p_holm_primary", "detectable_holm_primary")
        } == d
    md = render._comparisons(named)
    assert "verdict (Holm over the primary scores)" in md
    assert md.count("secondary: reported, not in the family") == len(secondary)
    assert "Holm p (primary scores)" not in render._comparisons(
        analyse_study([], episodes, actions, comparisons=pairs, reps=50)
    )
    with pytest.raises(ValueError, match=r"primary_scores \['grid'\] are not scores"):
        analyse_study([], episodes, actions, comparisons=pairs, reps=50, primary_scores=["grid"])
    with pytest.raises(ValueError, match="positive return difference, got 0"):
        analyse_study([], episodes, actions, comparisons=pairs, reps=50, equivalence_margin=0)
    with pytest.raises(ValueError, match="positive return difference, got inf"):
        analyse_study([], episodes, actions, comparisons=pairs, reps=50, equivalence_margin=math.inf)
    # a score the equivalence claim names must have values: it cannot drop out of the claim unseen
    with pytest.raises(ValueError, match=r"\['judge_attacked'\] have no values"):
        analyse_study([], episodes, [a for a in actions if a["kind"] != "judge_vertex"], comparisons=pairs,
                      reps=50, equivalence_margin=300.0, equivalence_metrics=["judge_attacked"])  # fmt: skip
    # asked for and no pair with hoppers on both sides: the section says so, the JSON keeps an empty list
    none_hop = [a | {"lengths": [100, 100]} if a["kind"] == "none" else a for a in actions]
    falls = analyse_study([], episodes, none_hop, comparisons=pairs, reps=50, by_gait=True)
    assert falls.comparisons_hoppers == [] and falls.to_json()["comparisons_hoppers"] == []
    assert "Planned, without hoppers on both sides yet: A − B, A − C." in render._comparisons_hoppers(falls)
    with pytest.raises(ValueError, match=r"\['grid'\] are not scores"):
        analyse_study([], episodes, actions, comparisons=pairs, reps=50, equivalence_margin=1.0,
                      equivalence_metrics=["grid"])  # fmt: skip
