"""Robustness grids on a short-trained Hopper-v4 policy, sweeps through Hydra launchers, plots, layers."""

import ast
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import tiny_run

from torchrl_robust.config import compose_config, validate_config
from torchrl_robust.evaluation import evaluate_grid, mean_ci, parse_perturbation, write_summary
from torchrl_robust.evaluation.plots import plot_summary
from torchrl_robust.evaluation.summary import SUMMARY_COLUMNS
from torchrl_robust.trainers import train

ROOT = Path(__file__).resolve().parents[1]
EVALUATION = ROOT / "torchrl_robust" / "evaluation"
# each module imports only modules of lower layers (the package docstring lists them)
LAYERS = {
    "sweep": 1, "stats": 1, "cost": 1, "judges": 1,
    "grid": 2, "summary": 2, "record": 2,
    "job": 3, "plots": 3, "study": 3,
    "analysis": 4,
    "render": 5,
    "summarize": 6, "report": 6,
}  # fmt: skip


def _train_tiny(run_dir, algo="ear_ddpg", seed=0):
    overrides = [f"algo={algo}", f"seed={seed}", "logger=csv", *tiny_run()]
    cfg = compose_config(overrides)
    return train(cfg, run_dir)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("trained")
    # another seed for the second run: a judge critic from the same initialisation can pick the same vertices
    for algo, seed in (("ddpg", 1), ("ear_ddpg", 0)):
        _train_tiny(root / algo, algo=algo, seed=seed)
    return root


def test_parse_perturbation():
    assert parse_perturbation("none") == ("none", 0.0)
    assert parse_perturbation("vertex:0.1") == ("vertex", 0.1)
    with pytest.raises(ValueError, match="kind 'worst'"):
        parse_perturbation("worst:0.1")
    with pytest.raises(ValueError, match="needs a level"):
        parse_perturbation("vertex")
    with pytest.raises(ValueError, match="outside"):
        parse_perturbation("random_action:1.5")


def test_grid_rows_are_correct_and_paired(trained):
    kwargs = dict(
        masses=[0.5, 1.0],
        frictions=[1.0, 1.5],
        perturbations=["none", "vertex:0.2", "random_action:0.3", "nr_random:0.2"],
        episodes=3,
        workers=2,
    )
    out = evaluate_grid(trained / "ear_ddpg", **kwargs)
    rows = out["rows"]
    assert out["cells"] == len(rows) == 2 * 2 * 4
    assert out["run"]["algo"] == "ear_ddpg" and out["episode_seeds"] == [12345, 12346, 12347]
    for row in rows:
        stats = mean_ci(row["returns"])
        assert row["episodes"] == 3 == len(row["returns"])
        assert row["return_mean"] == pytest.approx(stats["mean"])
        assert row["ci_low"] <= row["return_mean"] <= row["ci_high"]
    # same seeds -> same episodes: a second evaluation (one worker) reproduces every return
    again = evaluate_grid(trained / "ear_ddpg", **{**kwargs, "workers": 1})
    assert [r["returns"] for r in again["rows"]] == [r["returns"] for r in rows]
    by_cell = {(r["mass"], r["friction"], r["kind"]): r for r in rows}
    # the mass really changes what happens
    assert by_cell[(0.5, 1.0, "none")]["returns"] != by_cell[(1.0, 1.0, "none")]["returns"]


@pytest.mark.parametrize("cell", [(0.5, 1.0, "none"), (1.0, 1.5, "vertex:0.2")])
def test_batched_episodes_are_the_single_env_episodes(trained, cell):
    """The grid's side-by-side episodes (one vector env) equal one env seeded seed + e, episode by episode."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchrl_robust import set_mujoco_scales
    from torchrl_robust.evaluation.grid import Cell, _policy, load_run, parse_perturbation
    from torchrl_robust.trainers.factories import mix_transform

    mass, friction, perturbation = cell
    # two cells with early, uneven episode ends first: the compared one is the worker's third
    out = evaluate_grid(
        trained / "ear_ddpg", masses=[mass], frictions=[friction], episodes=4, seed=7, workers=1,
        perturbations=["random_action:0.3", "nr_random:0.2", perturbation],
    )  # fmt: skip
    (row,) = [r for r in out["rows"] if r["kind"] == perturbation.partition(":")[0]]
    _, env, agent = load_run(trained / "ear_ddpg")
    set_mujoco_scales(env, mass_scale=mass, friction_scale=friction)
    policy, alpha = _policy(agent, Cell(mass, friction, *parse_perturbation(perturbation)))
    mix_transform(env).alpha = alpha
    returns, lengths = [], []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for episode in range(4):
            env.set_seed(7 + episode)
            rollout = env.rollout(100_000, policy, break_when_any_done=True)
            returns.append(rollout["next", "reward"].sum().item())
            lengths.append(rollout.numel())
    assert row["lengths"] == lengths
    assert row["returns"] == pytest.approx(returns, rel=1e-4)
    assert len(set(lengths)) > 1 or len(set(returns)) > 1  # the seeds really give different episodes


def test_judge_critic_searches_the_attack(trained, tmp_path):
    """judge_vertex cells attack with another run's critic; judged by its own critic it is the vertex cell."""
    ear, ddpg = trained / "ear_ddpg", trained / "ddpg"
    kwargs = dict(perturbations=["none", "vertex:0.2", "judge_vertex:0.2"], episodes=3, workers=1)
    own = evaluate_grid(ear, judge=ear, **kwargs)
    rows = {r["kind"]: r for r in own["rows"]}
    assert rows["judge_vertex"]["returns"] == rows["vertex"]["returns"]
    run = own["run"]
    assert run["judge"] == str(ear) and run["attack_alpha"] == 0.1  # the checks are at the training alpha
    assert run["judge_attack_drop"] == pytest.approx(run["attack_drop"])
    assert run["judge_q_bias_ratio"] == pytest.approx(run["q_bias_ratio"])
    other = evaluate_grid(ear, judge=ddpg, **kwargs)
    judged = {r["kind"]: r for r in other["rows"]}
    assert judged["none"]["returns"] == rows["none"]["returns"]  # the judge changes only the attack
    assert judged["judge_vertex"]["returns"] != rows["vertex"]["returns"]  # another critic, other vertices
    assert other["run"]["judge_q_bias_ratio"] != pytest.approx(run["q_bias_ratio"])
    with pytest.raises(ValueError, match="judge_vertex cells need a judge"):
        evaluate_grid(ear, **kwargs)
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        evaluate_grid(ear, judge=tmp_path, **kwargs)
    # a grid job checks its judge once, before any run: no job of failed entries
    from torchrl_robust.evaluation.job import run_grid_job

    bad = compose_config(
        [f"checkpoint={ear}", "grid.perturbations=[none,judge_vertex:0.1]", f"grid.judge={tmp_path}"]
    )
    with pytest.raises(ValueError, match="is not a finished run with a checkpoint"):
        run_grid_job(bad, tmp_path / "job")
    assert not (tmp_path / "job" / "grid.json").exists()
    with pytest.raises(ValueError, match=r"grid\.judge is unset"):
        validate_config(compose_config(["grid.perturbations=[none,judge_vertex:0.1]"]))


def test_grid_rejects_bad_factors(trained):
    with pytest.raises(ValueError, match="mass factor 0 must be positive"):
        evaluate_grid(trained / "ddpg", masses=[0], episodes=1)


def test_grid_job_redoes_only_what_is_not_finished(trained, tmp_path):
    from torchrl_robust.evaluation.job import run_grid_job

    def job(*overrides):
        return run_grid_job(
            compose_config([f"checkpoint={trained / 'ddpg'}", "grid.workers=1", *overrides]), tmp_path
        )

    first = job("grid.episodes=1")
    assert "reused" not in first and first["grid"]["episodes"] == 1
    written = (tmp_path / "grid.json").stat().st_mtime_ns
    again = job("grid.episodes=1", "grid.workers=2")  # workers do not change the answer
    assert again["reused"] and (tmp_path / "grid.json").stat().st_mtime_ns == written
    assert [r["rows"][0]["returns"] for r in again["runs"]] == [
        r["rows"][0]["returns"] for r in first["runs"]
    ]
    assert "reused" not in job("grid.episodes=1", "resume=false")
    assert "reused" not in job("grid.episodes=2")  # another grid
    # a grid.json of an older checkpoint of the run is not taken for this one
    payload = json.loads((tmp_path / "grid.json").read_text())
    payload["runs"][0]["run"]["frames"] -= 50
    (tmp_path / "grid.json").write_text(json.dumps(payload))
    assert "reused" not in job("grid.episodes=2")


# the summary callback's tables without its figures (they have their own tests)
NO_FIGURES = "hydra.callbacks.summary.plots=false"


def _run_sweep(sweep_dir, launcher, *overrides, workers=1, timeout=600):
    cmd = [
        sys.executable,
        str(ROOT / "run.py"),
        "-m",
        "+sweep=body_mass",
        f"hydra/launcher={launcher}",
        "grid.masses=[0.5,1.0]",
        "grid.episodes=2",
        f"grid.workers={workers}",
        f"hydra.sweep.dir={sweep_dir}",
        *overrides,
    ]
    env = {**os.environ, "WANDB_MODE": "disabled"}
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def _summary(sweep_dir):
    with open(sweep_dir / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("launcher", ["basic", "local", "submitit_local"])
def test_sweep_over_checkpoints_aggregates(trained, tmp_path, launcher):
    # sequential (basic) and parallel jobs each lock their own job folder: none waits on another
    sweep = tmp_path / launcher
    proc = _run_sweep(sweep, launcher, f"checkpoint={trained / 'ddpg'},{trained / 'ear_ddpg'}")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    rows = _summary(sweep)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert sorted({r["label"] for r in rows}) == ["DDPG", "EAR-DDPG"]
    assert {float(r["mass"]) for r in rows} == {0.5, 1.0}
    payload = json.loads((sweep / "summary.json").read_text())
    assert payload["jobs"] == 2 and payload["failed_jobs"] == []
    assert (sweep / "mass_curves.png").exists()


def test_grid_workers_inside_the_joblib_launcher_match_one_worker(trained, tmp_path):
    # a loky worker's process-wide start method is "loky", which the grid pool's spawned children
    # inherit and cannot resolve: they died at start and the pool respawned them forever (a hang,
    # hence the timeout)
    run = f"checkpoint={trained / 'ear_ddpg'}"
    # the reference: one worker, in the multirun's own process (no loky worker to start)
    one = _run_sweep(tmp_path / "one", "basic", run, NO_FIGURES)
    two = _run_sweep(tmp_path / "two", "local", run, workers=2, timeout=300)
    assert two.returncode == 0, two.stderr[-3000:]
    assert "cannot find context" not in two.stderr
    assert one.returncode == 0, one.stderr[-3000:]
    returns = [[r["return_mean"] for r in _summary(tmp_path / name)] for name in ("one", "two")]
    assert len(returns[0]) == 2 and returns[0] == returns[1]


def test_failing_job_is_reported_and_the_rest_survive(trained, tmp_path):
    sweep = tmp_path / "failing"
    proc = _run_sweep(sweep, "local", f"checkpoint={trained / 'ddpg'},{tmp_path / 'no_such_run'}", NO_FIGURES)
    assert proc.returncode != 0  # the multirun reports the failure...
    rows = _summary(sweep)  # ...and the summary still has everything
    failed = [r for r in rows if r["status"] == "failed"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(failed) == 1 and "no run directory" in failed[0]["error"]
    assert len(ok) == 2 and {r["label"] for r in ok} == {"DDPG"}


def test_summary_cli_rebuilds(trained, tmp_path):
    sweep = tmp_path / "cli"
    # the callback told to draw nothing: the tables only, the figures left to the CLI
    assert _run_sweep(sweep, "basic", f"checkpoint={trained / 'ear_ddpg'}", NO_FIGURES).returncode == 0
    assert len(_summary(sweep)) == 2 and not list(sweep.glob("*.png"))
    for name in ("summary.csv", "summary.json"):
        (sweep / name).unlink()
    proc = subprocess.run(
        [sys.executable, "-m", "torchrl_robust.evaluation", str(sweep)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert len(_summary(sweep)) == 2 and (sweep / "mass_curves.png").exists()


def test_plots_from_a_summary_fixture(tmp_path):
    """A synthetic sweep: 3 algorithms × 2 seeds × 3 masses × 2 frictions."""
    fields = SUMMARY_COLUMNS
    with open(tmp_path / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for label, algo, base in (
            ("DDPG", "ddpg", 800),
            ("AR-DDPG (1:1)", "ar_ddpg", 1500),
            ("EAR-DDPG", "ear_ddpg", 1600),
        ):
            for seed in (0, 1):
                for m in (0.5, 1.0, 1.5):
                    for fr in (0.5, 1.0):
                        w.writerow(
                            {
                                "status": "ok",
                                "job": f"{algo}{seed}",
                                "algo": algo,
                                "label": label,
                                "alpha": 0.1,
                                "seed": seed,
                                "env": "Hopper-v4",
                                "mass": m,
                                "friction": fr,
                                "perturbation": "none",
                                "level": 0.0,
                                "return_mean": base * fr / m + 10 * seed,
                                "episodes": 10,
                            }
                        )
    paths = plot_summary(tmp_path / "summary.csv", tmp_path)
    names = sorted(p.name for p in paths)
    assert names == ["heatmaps.png", "mass_curves.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_write_summary_lists_incomplete_jobs(tmp_path):
    job = tmp_path / "0_job" / ".hydra"
    job.mkdir(parents=True)
    (job / "overrides.yaml").write_text("- seed=0\n")
    payload = write_summary(tmp_path)
    assert payload["jobs"] == 1 and payload["failed_jobs"] == ["0_job"]
    assert _summary(tmp_path)[0]["status"] == "incomplete"


def _evaluation_imports(path: Path) -> set[str]:
    """The ``torchrl_robust.evaluation`` modules a file imports, at the top or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.startswith("torchrl_robust.evaluation.")
        ):
            found.add(node.module.split(".")[2])
        elif isinstance(node, ast.Import):
            found |= {
                a.name.split(".")[2] for a in node.names if a.name.startswith("torchrl_robust.evaluation.")
            }
    return found


def test_evaluation_modules_import_only_lower_layers():
    modules = {p.stem for p in EVALUATION.glob("*.py")} - {"__init__", "__main__"}
    assert modules == set(LAYERS), f"place the new module(s) {modules - set(LAYERS)} in LAYERS"
    upward = {
        (name, imported)
        for name in modules
        for imported in _evaluation_imports(EVALUATION / f"{name}.py")
        if LAYERS[imported] >= LAYERS[name]
    }
    assert not upward, f"imports of a module's own or a higher layer: {sorted(upward)}"


def test_reading_and_summaries_load_no_plots():
    """The package, the summary, the job and the record import neither the plots nor matplotlib (the
    optional plots extra), nor torch: an evaluation rerun that finds its work done reads files only."""
    code = (
        "import sys, torchrl_robust.evaluation, torchrl_robust.evaluation.summary, "
        "torchrl_robust.evaluation.summarize, torchrl_robust.evaluation.job, "
        "torchrl_robust.evaluation.record; "
        "print(sorted(m for m in sys.modules if m in ('matplotlib', 'torchrl_robust.evaluation.plots', "
        "'torchrl_robust.evaluation.report', 'torch', 'tensordict', 'torchrl')))"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_write_summary_draws_only_with_a_plot_function(tmp_path):
    with pytest.raises(ValueError, match="summarize_sweep"):
        write_summary(tmp_path, plots=True)
    job = tmp_path / "0_job"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
    result = {"status": "complete", "algo": "ddpg", "alpha": 0.1, "seed": 0, "env": "Hopper-v4",
              "final_eval_return": 12.0}  # fmt: skip
    (job / "result.json").write_text(json.dumps(result))
    drawn = []

    def plot(summary_csv, out):
        drawn.append((summary_csv, out))
        return [out / "fake.png"]

    payload = write_summary(tmp_path, plots=plot)
    assert drawn == [(tmp_path / "summary.csv", tmp_path)] and payload["plots"] == [
        str(tmp_path / "fake.png")
    ]
    assert json.loads((tmp_path / "summary.json").read_text())["plots"] == payload["plots"]
    assert _summary(tmp_path)[0]["label"] == "DDPG" and _summary(tmp_path)[0]["return_mean"] == "12.0"


def test_a_summary_is_rebuilt_only_when_its_jobs_files_change(tmp_path):
    """A rerun that changed no job's files (every job resumed) keeps summary.csv / .json as they are."""
    job = tmp_path / "0_job"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
    result = {"status": "complete", "algo": "ar_ddpg", "update_ratio": 10, "schedule": "extra", "alpha": 0.1,
              "seed": 0, "env": "Hopper-v4", "final_eval_return": 12.0}  # fmt: skip
    (job / "result.json").write_text(json.dumps(result))
    first = write_summary(tmp_path)
    files = {p: p.stat().st_mtime_ns for p in tmp_path.glob("summary.*")}
    (job / ".hydra" / "overrides.yaml").write_text("- seed=0\n")  # Hydra rewrites it on every rerun
    again = write_summary(tmp_path)  # the files' payload (a one-seed interval is NaN, never equal to itself)
    assert json.dumps(again) == json.dumps(first, default=float)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("summary.*")} == files
    (job / "result.json").write_text(json.dumps({**result, "final_eval_return": 13.0}))  # a job that changed
    assert write_summary(tmp_path)["by_algorithm"][0]["return_mean"] == 13.0
    assert (
        _summary(tmp_path)[0]["label"] == "AR-DDPG (10:1)" and _summary(tmp_path)[0]["return_mean"] == "13.0"
    )
    drawn = []

    def plot(summary_csv, out):
        drawn.append(out)
        (out / "fake.png").write_bytes(b"png")
        return [out / "fake.png"]

    write_summary(tmp_path, plots=plot)  # figures asked for: the summary had none, so they are drawn
    write_summary(tmp_path, plots=plot)  # and then they are there
    assert drawn == [tmp_path]
    (tmp_path / "fake.png").unlink()  # a figure gone is drawn again
    write_summary(tmp_path, plots=plot)
    assert drawn == [tmp_path, tmp_path]
