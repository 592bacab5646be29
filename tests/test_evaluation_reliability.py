"""Evaluation that never loses or mis-pools a run: failed, unfinished and duplicate runs; per-run checks.

Real tiny Hopper-v4 runs: one trained, the others copied from it and damaged the ways a
killed or interrupted run is (a truncated ``state.pt``, a ``checkpoints/`` with only the
temporary folder of a first checkpoint, no complete ``result.json``).
"""

import csv
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch
from conftest import tiny_run

from torchrl_robust.config import compose_config
from torchrl_robust.evaluation import evaluate_grid, write_summary
from torchrl_robust.evaluation.analysis import analyse_study
from torchrl_robust.evaluation.job import EvaluationJobError, run_grid_job
from torchrl_robust.evaluation.record import record_sweep
from torchrl_robust.evaluation.render import render_markdown
from torchrl_robust.evaluation.study import load_episodes
from torchrl_robust.evaluation.sweep import EvaluationWarning, evaluation_records, mark_duplicates
from torchrl_robust.trainers import attack_drop, critic_calibration, run_episodes, train
from torchrl_robust.trainers.checkpoint import CheckpointError, CheckpointManager, CheckpointWarning
from torchrl_robust.trainers.lock import RunLockedError
from torchrl_robust.trainers.runs import load_run

ROOT = Path(__file__).resolve().parents[1]
GRID = ["grid.masses=[1.0]", "grid.perturbations=[none]", "grid.episodes=2", "grid.workers=1"]


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    run = tmp_path_factory.mktemp("good") / "run"
    train(compose_config(["algo=ear_ddpg", "seed=0", "logger=csv", *tiny_run()]), run)
    return run


def _copy(run: Path, dest: Path, *, seed: int | None = None) -> Path:
    shutil.copytree(run, dest)
    if seed is not None:  # another experiment's config, the same weights
        cfg = dest / "config.yaml"
        cfg.write_text(cfg.read_text().replace("seed: 0\n", f"seed: {seed}\n", 1))
    return dest


def _damage_final_checkpoint(run: Path) -> Path:
    """As after a disk fault: a valid earlier checkpoint (at 300 frames) and the final one truncated."""
    state, final = CheckpointManager(run / "checkpoints").load()
    state["run_state"]["frames"] = 300
    # saved aside and moved in, so that the run's own checkpoints (and `latest`: the final one) stay
    earlier = CheckpointManager(run / "aside").save(state, frames=300)
    earlier.rename(run / "checkpoints" / earlier.name)
    shutil.rmtree(run / "aside")
    (final / "state.pt").write_bytes((final / "state.pt").read_bytes()[:100])
    return run


def _truncate_checkpoints(run: Path) -> Path:
    for path in run.glob("checkpoints/checkpoint-*/state.pt"):
        path.write_bytes(path.read_bytes()[:100])
    return run


def _unfinish(run: Path) -> Path:
    (run / "result.json").unlink()  # as after a kill: the last periodic checkpoint, no result
    return run


def _job(folder: Path, out: Path, *overrides: str) -> dict:
    (out / ".hydra").mkdir(parents=True, exist_ok=True)  # a sweep's job folder, for write_summary
    (out / ".hydra" / "overrides.yaml").write_text(f"- checkpoint={folder}\n")
    return run_grid_job(compose_config([f"checkpoint={folder}", *GRID, *overrides]), out)


def _failing_job(folder: Path, out: Path, *overrides: str) -> dict:
    """:func:`_job` of a job with failed runs: it raises once its files are written; its payload."""
    with pytest.raises(EvaluationJobError) as caught:
        _job(folder, out, *overrides)
    return caught.value.payload


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_bad_run_fails_alone_and_the_others_are_written(good, tmp_path, monkeypatch):
    runs = tmp_path / "runs"
    _copy(good, runs / "a_good")
    _truncate_checkpoints(_copy(good, runs / "b_truncated", seed=1))
    killed = runs / "c_killed"  # killed while writing its first checkpoint: only the temporary folder
    (killed / "checkpoints" / ".checkpoint-300.tmp").mkdir(parents=True)
    shutil.copyfile(good / "config.yaml", killed / "config.yaml")
    sweep = tmp_path / "sweep"
    with pytest.warns(EvaluationWarning, match="b_truncated was not evaluated"):
        payload = _failing_job(runs, sweep / "job")
    by_name = {Path(r["run"]["run_dir"]).name: r["run"] for r in payload["runs"]}
    assert [by_name[n]["status"] for n in ("a_good", "b_truncated", "c_killed")] == ["ok", "failed", "failed"]
    assert (
        "CheckpointError" in by_name["b_truncated"]["error"] and "state.pt" in by_name["b_truncated"]["error"]
    )
    assert "has no checkpoint" in by_name["c_killed"]["error"]
    assert by_name["b_truncated"]["seed"] == 1 and by_name["c_killed"]["algo"] == "ear_ddpg"  # named
    written = json.loads((sweep / "job" / "grid.json").read_text())
    assert [len(r["rows"]) for r in written["runs"]] == [1, 0, 0]
    assert all(r["wall_time_s"] >= 0 for r in written["runs"])  # run.py sums them
    rows = _csv(sweep / "job" / "grid.csv")
    assert [(Path(r["run_dir"]).name, r["status"]) for r in rows] == [
        ("a_good", "ok"), ("b_truncated", "failed"), ("c_killed", "failed"),
    ]  # fmt: skip
    assert rows[1]["error"] and rows[1]["return_mean"] == "" and rows[0]["return_mean"] != ""
    summary = write_summary(sweep)
    rows = _csv(sweep / "summary.csv")
    assert sorted(r["status"] for r in rows) == ["failed", "failed", "ok"]
    assert all(r["error"] for r in rows if r["status"] == "failed")
    assert [a["seeds"] for a in summary["by_algorithm"]] == [1]
    # a rerun retries the failed runs and keeps the one that was evaluated
    import torchrl_robust.evaluation.job as job

    evaluated = []
    monkeypatch.setattr(job, "evaluate_grid", lambda run, **kw: evaluated.append(Path(run).name) or 1 / 0)
    with pytest.warns(EvaluationWarning):
        again = _failing_job(runs, sweep / "job")
    assert evaluated == ["b_truncated", "c_killed"]
    assert again["runs"][0] == payload["runs"][0] and "ZeroDivisionError" in again["runs"][1]["run"]["error"]


def test_a_job_killed_between_runs_resumes_after_its_last_finished_run(good, tmp_path, monkeypatch):
    import torchrl_robust.evaluation.job as job

    runs = tmp_path / "runs"
    for i, name in enumerate(("a", "b", "c")):
        _copy(good, runs / name, seed=i)
    real, evaluated = job.evaluate_grid, []

    def killed_on_the_third(run, **kw):  # KeyboardInterrupt is not caught per run, as a kill is not
        if Path(run).name == "c":
            raise KeyboardInterrupt
        evaluated.append(Path(run).name)
        return real(run, **kw)

    monkeypatch.setattr(job, "evaluate_grid", killed_on_the_third)
    with pytest.raises(KeyboardInterrupt):
        _job(runs, tmp_path / "job")
    assert not (tmp_path / "job" / "grid.json").exists()  # never a result that lacks a run
    progress = json.loads((tmp_path / "job" / job.PROGRESS_FILE).read_text())
    assert [Path(r["run"]["run_dir"]).name for r in progress["runs"]] == ["a", "b"]
    # another grid is not answered by that progress; the same grid resumes at c
    monkeypatch.setattr(
        job, "evaluate_grid", lambda run, **kw: evaluated.append(Path(run).name) or real(run, **kw)
    )
    evaluated.clear()
    payload = _job(runs, tmp_path / "job")
    assert evaluated == ["c"] and [r["run"]["status"] for r in payload["runs"]] == ["ok"] * 3
    kept = json.loads(json.dumps(payload["runs"][:2], default=float))  # as written: tuples are lists
    assert [r["rows"] for r in kept] == [r["rows"] for r in progress["runs"]]  # a and b were not rerun
    assert not (tmp_path / "job" / job.PROGRESS_FILE).exists()  # grid.json replaced it
    evaluated.clear()
    assert _job(runs, tmp_path / "job")["reused"] and evaluated == []
    assert _job(f"{runs}/", tmp_path / "job")["reused"]  # checkpoint=x/ is checkpoint=x
    monkeypatch.chdir(tmp_path)  # and so are ./x and x relative to the working directory
    assert _job("./runs", tmp_path / "job")["reused"] and _job("runs", tmp_path / "job")["reused"]
    assert evaluated == []
    # killed after a new run's entry was saved but before grid.json was rewritten: the rerun
    # evaluates nothing and still writes the whole job
    _copy(good, runs / "d", seed=3)
    real_write_csv = job._write_csv

    def killed_before_writing(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(job, "_write_csv", killed_before_writing)
    evaluated.clear()
    with pytest.raises(KeyboardInterrupt):
        _job(runs, tmp_path / "job")
    assert evaluated == ["d"]
    monkeypatch.setattr(job, "_write_csv", real_write_csv)
    evaluated.clear()
    payload = _job(runs, tmp_path / "job")
    assert evaluated == [] and "reused" not in payload and payload["reused_runs"] == 4
    assert len(json.loads((tmp_path / "job" / "grid.json").read_text())["runs"]) == 4
    # resume=false drops the progress file at once: a redo cut before its first run keeps nothing old
    (tmp_path / "job" / job.PROGRESS_FILE).write_text(json.dumps(progress))
    monkeypatch.setattr(job, "evaluate_grid", lambda run, **kw: (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        _job(runs, tmp_path / "job", "resume=false")
    assert not (tmp_path / "job" / job.PROGRESS_FILE).exists()
    # a progress file of another grid, or one torn by a kill, answers nothing
    monkeypatch.setattr(
        job, "evaluate_grid", lambda run, **kw: evaluated.append(Path(run).name) or real(run, **kw)
    )
    for text in (json.dumps({**progress, "grid": {"episodes": 99}}), '{"checkpoint": '):
        (tmp_path / "job" / "grid.json").unlink()
        (tmp_path / "job" / job.PROGRESS_FILE).write_text(text)
        evaluated.clear()
        assert "reused" not in _job(runs, tmp_path / "job") and evaluated == ["a", "b", "c", "d"]


def test_an_unfinished_run_is_named_and_left_out_unless_allowed(good, tmp_path):
    runs = tmp_path / "runs"
    _copy(good, runs / "finished")
    _unfinish(_copy(good, runs / "interrupted", seed=1))
    with pytest.warns(EvaluationWarning, match=r"interrupted is unfinished \(a checkpoint at 600 of 600"):
        payload = _job(runs, tmp_path / "sweep" / "job")
    status = {
        Path(r["run"]["run_dir"]).name: (r["run"]["status"], r["run"]["complete"]) for r in payload["runs"]
    }
    assert status == {"finished": ("ok", True), "interrupted": ("unfinished", False)}
    grid_rows = _csv(tmp_path / "sweep" / "job" / "grid.csv")
    assert [(r["status"], r["complete"], r["frames"]) for r in grid_rows] == [
        ("ok", "True", "600"), ("unfinished", "False", "600"),
    ]  # fmt: skip
    summary = write_summary(tmp_path / "sweep")
    assert [a["seeds"] for a in summary["by_algorithm"]] == [1] and summary["failed_jobs"] == []
    assert [e["status"] for e in summary["excluded_runs"]] == ["unfinished"]
    rows = _csv(tmp_path / "sweep" / "summary.csv")
    assert {(r["status"], r["complete"]) for r in rows} == {("ok", "True"), ("unfinished", "False")}
    assert "grid.allow_incomplete=false" in next(r["error"] for r in rows if r["status"] == "unfinished")
    assert [r["seed"] for r in load_episodes(tmp_path / "sweep")] == [0]  # the report never sees it
    # allowed: counted, and still marked as not complete
    with pytest.warns(EvaluationWarning, match="interrupted is unfinished"):
        allowed = _job(runs, tmp_path / "allowed" / "job", "grid.allow_incomplete=true")
    assert [r["run"]["status"] for r in allowed["runs"]] == ["ok", "ok"]
    summary = write_summary(tmp_path / "allowed")
    assert [a["seeds"] for a in summary["by_algorithm"]] == [2]
    assert sorted(r["complete"] for r in _csv(tmp_path / "allowed" / "summary.csv")) == ["False", "True"]


def test_a_finished_run_whose_final_checkpoint_is_damaged_is_failed_in_every_table(good, tmp_path):
    """Its earlier checkpoint is not the finished run: never ``ok, complete=True`` at fewer frames."""
    runs = tmp_path / "runs"
    _copy(good, runs / "a_good")
    damaged = _damage_final_checkpoint(_copy(good, runs / "b_damaged", seed=1))
    assert json.loads((damaged / "result.json").read_text())["frames"] == 600
    sweep = tmp_path / "sweep"
    with pytest.warns(CheckpointWarning), pytest.warns(EvaluationWarning, match="b_damaged was not"):
        payload = _failing_job(runs, sweep / "job")
    by_name = {Path(r["run"]["run_dir"]).name: r["run"] for r in payload["runs"]}
    assert by_name["a_good"]["status"] == "ok" and by_name["b_damaged"]["status"] == "failed"
    error = by_name["b_damaged"]["error"]
    assert "finished at 600 frames (result.json)" in error and "checkpoint-000000000300, is at 300" in error
    rows = _csv(sweep / "job" / "grid.csv")
    assert [(Path(r["run_dir"]).name, r["status"], r["complete"]) for r in rows] == [
        ("a_good", "ok", "True"), ("b_damaged", "failed", ""),
    ]  # fmt: skip
    summary = write_summary(sweep)
    assert sorted(r["status"] for r in _csv(sweep / "summary.csv")) == ["failed", "ok"]
    assert [a["seeds"] for a in summary["by_algorithm"]] == [1]
    assert [r["seed"] for r in load_episodes(sweep)] == [0]  # the report never sees it
    # nor is it taken as a finished judge, by a job or by evaluate_grid
    judged = ['grid.perturbations=[none,"judge_vertex:0.1"]', f"grid.judge={damaged}"]
    with pytest.warns(CheckpointWarning), pytest.raises(ValueError, match="finished at 600 frames"):
        _job(good, tmp_path / "judged", *judged)
    assert not (tmp_path / "judged" / "grid.json").exists()
    with pytest.warns(CheckpointWarning), pytest.raises(ValueError, match=r"cannot judge: .*finished at 600"):
        evaluate_grid(good, perturbations=["none", "judge_vertex:0.1"], episodes=1, workers=1, judge=damaged)
    # nor recorded as the finished run, and a refused run leaves nothing in the record
    (damaged / ".hydra").mkdir()
    (damaged / ".hydra" / "overrides.yaml").write_text("- seed=1\n")
    with pytest.warns(CheckpointWarning), pytest.raises(CheckpointError, match="finished at 600 frames"):
        record_sweep(runs, tmp_path / "record", training=True)
    assert not (tmp_path / "record").exists() or not any((tmp_path / "record").iterdir())


def test_a_job_with_failed_runs_exits_non_zero_and_says_how_many(good, tmp_path):
    """A judge job whose only run failed used to exit 0 and print "1 run(s) evaluated"."""
    broken = _truncate_checkpoints(_copy(good, tmp_path / "runs" / "broken", seed=1))
    out = tmp_path / "judged"
    cmd = [sys.executable, "run.py", f"checkpoint={broken}", 'grid.perturbations=[none,"judge_vertex:0.1"]',
           f"grid.judge={good}", *GRID, f"hydra.run.dir={out}"]  # fmt: skip
    env = {**os.environ, "WANDB_MODE": "disabled"}
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode != 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "run(s) evaluated" not in proc.stdout
    assert f"1 of 1 run(s) under checkpoint={broken} could not be evaluated" in proc.stderr
    assert f"{broken}: CheckpointError: no usable checkpoint" in proc.stderr
    (entry,) = json.loads((out / "grid.json").read_text())["runs"]  # written before it failed
    assert entry["run"]["status"] == "failed"
    # the same without a judge, and the error holds what the job would have returned
    _copy(good, tmp_path / "runs" / "good")
    with pytest.warns(EvaluationWarning), pytest.raises(EvaluationJobError) as caught:
        _job(tmp_path / "runs", tmp_path / "plain")
    assert str(caught.value).startswith("1 of 2 run(s) under checkpoint=")
    assert [r["run_dir"] for r in caught.value.failed] == [str(broken)]
    assert [r["run"]["status"] for r in caught.value.payload["runs"]] == ["failed", "ok"]


def test_a_second_job_into_a_folder_in_use_exits_at_once_naming_the_first(good, tmp_path):
    """The evaluation folder's lock: a job writing it (here a process holding its lock) keeps others out."""
    out = tmp_path / "job"
    code = (
        "import sys; from torchrl_robust.trainers.lock import RunLock\n"
        "lock = RunLock(sys.argv[1]).acquire()  # held while this process lives\n"
        "print('held', flush=True); sys.stdin.read()"
    )
    first = subprocess.Popen(
        [sys.executable, "-c", code, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert first.stdout.readline().strip() == "held"
        with pytest.raises(RunLockedError, match=rf"in use by another evaluation job, pid {first.pid} on "):
            _job(good, out)
        assert not (out / "grid.json").exists() and not (out / "grid.partial.json").exists()
    finally:
        first.stdin.close()  # the holder exits, and the kernel drops its lock
        first.wait(timeout=60)
    assert _job(good, out)["runs"][0]["run"]["status"] == "ok"  # free once the first one ended
    assert _job(good, out)["reused"]  # and a job's own lock does not outlive it


def test_two_copies_of_a_run_are_never_two_seeds(good, tmp_path):
    _unfinish(_copy(good, tmp_path / "early"))  # the same config: e.g. the run's first checkpoint
    with pytest.warns(EvaluationWarning, match="same run config"):
        payload = _job(tmp_path / "early", tmp_path / "sweep" / "0_early")
        _job(good, tmp_path / "sweep" / "1_finished")
        records = evaluation_records(tmp_path / "sweep")
    assert payload["runs"][0]["run"]["status"] == "unfinished"  # alone in its job: not a duplicate yet
    # across the sweep's jobs: the finished copy is kept, the other is a duplicate of it
    assert {(r["job"], r["status"], r.get("duplicate_of")) for r in records} == {
        ("0_early", "duplicate", str(good)), ("1_finished", "ok", None),
    }  # fmt: skip
    with pytest.warns(EvaluationWarning, match="same run config"):
        summary = write_summary(tmp_path / "sweep")
    assert [a["seeds"] for a in summary["by_algorithm"]] == [1]
    rows = _csv(tmp_path / "sweep" / "summary.csv")
    assert "duplicate of" in next(r["error"] for r in rows if r["status"] == "duplicate")
    # in one job, both finished at the same frames: the first is kept
    _copy(good, tmp_path / "both" / "a")
    _copy(good, tmp_path / "both" / "b")
    with pytest.warns(EvaluationWarning, match="same run config"):
        payload = _job(tmp_path / "both", tmp_path / "sweep2" / "job")
    assert [(r["run"]["status"], r["run"].get("duplicate_of")) for r in payload["runs"]] == [
        ("ok", None), ("duplicate", str(tmp_path / "both" / "a")),
    ]  # fmt: skip


def test_mark_duplicates_keeps_the_finished_then_the_longer_copy():
    def run(name, frames, complete, seed=0, **kw):
        return {"run_dir": name, "algo": "ear_ddpg", "seed": seed, "alpha": 0.1, "env": "Hopper-v4",
                "config_id": "x", "frames": frames, "complete": complete, "status": "ok", **kw}  # fmt: skip

    runs = [run("short", 1000, True), run("long", 300_000, True), run("cut", 500_000, False),
            run("other_seed", 1000, True, seed=1), run("failed", 0, None, status="failed"),
            run("other_config", 1000, True, config_id="y")]  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        marked = mark_duplicates(runs)
    assert sorted(r["run_dir"] for r in marked) == ["cut", "short"]
    assert {r["run_dir"]: r["status"] for r in runs} == {
        "short": "duplicate", "long": "ok", "cut": "duplicate", "other_seed": "ok", "failed": "failed",
        "other_config": "ok",
    }  # fmt: skip
    assert all(r.get("duplicate_of") == "long" for r in marked) and len(caught) == 2
    assert "short" in str(caught[0].message) and "long" in str(caught[0].message)


def _reference_checks(run_dir: Path, seeds: list[int]) -> tuple[dict, dict, str]:
    """What run_episodes + critic_calibration / attack_drop give, one episode at a time, on one env."""
    cfg, env, agent = load_run(run_dir)
    nominal = run_episodes(env, agent.actor, episodes=len(seeds), seeds=seeds, critic=agent.critic)
    calibration = critic_calibration(nominal, gamma=cfg.optim.gamma, reward_scale=cfg.env.reward_scale)
    agent.attack.alpha = cfg.alpha
    attacked = run_episodes(
        env, agent.actor, episodes=len(seeds), seeds=seeds, alpha=cfg.alpha, adversary=agent.attack
    )
    return calibration, attack_drop(nominal, attacked), agent.attack.resolved_search


@pytest.mark.parametrize(
    "masses, perturbations",
    [([0.5], ["random_action:0.3"]), ([0.5, 1.0], ["none", "vertex:0.1"])],
    ids=["without_the_nominal_cells", "with_them"],
)
def test_per_run_checks_are_run_episodes_and_critic_calibration(good, masses, perturbations):
    out = evaluate_grid(good, masses=masses, perturbations=perturbations, episodes=3, seed=7, workers=2)
    calibration, drop, search = _reference_checks(good, [7, 8, 9])
    run = out["run"]
    assert run["attack_alpha"] == 0.1 and run["attack_search"] == search == "exhaustive"
    for key in ("q_bias", "q_bias_ratio", "q_mean", "mc_return"):
        assert run[key] == pytest.approx(calibration[key], rel=1e-4, abs=1e-6), key
    assert run["calibration_states"] == calibration["states"] > 0
    assert run["attack_drop"] == pytest.approx(drop["attack_drop"], rel=1e-3, abs=1e-3)
    assert run["attack_drop_ci"] == pytest.approx([drop["attack_drop_ci_low"], drop["attack_drop_ci_high"]],
                                                  rel=1e-3, abs=1e-3)  # fmt: skip
    # the checks' cells are run, not added to the grid's rows
    assert {(r["mass"], r["kind"]) for r in out["rows"]} == {
        (m, p.partition(":")[0]) for m in masses for p in perturbations
    }
    assert out["cells"] == len(out["rows"])


def test_checks_reach_grid_csv_summary_and_the_report(good, tmp_path):
    payload = _job(good, tmp_path / "sweep" / "job")
    run = payload["runs"][0]["run"]
    (grid_row,) = _csv(tmp_path / "sweep" / "job" / "grid.csv")
    write_summary(tmp_path / "sweep")
    (summary_row,) = _csv(tmp_path / "sweep" / "summary.csv")
    for key in ("q_bias", "q_bias_ratio", "q_mean", "mc_return", "attack_drop"):
        assert float(grid_row[key]) == float(summary_row[key]) == pytest.approx(run[key])
    assert grid_row["attack_search"] == summary_row["attack_search"] == "exhaustive"
    # the report's per-run table: the run's checks, and "–" for a run recorded before them
    result = json.loads((good / "result.json").read_text())
    training = [{**result, "label": "EAR-DDPG", "run_dir": str(good)},
                {**result, "seed": 1, "label": "EAR-DDPG", "run_dir": "old"}]  # fmt: skip
    episodes = load_episodes(tmp_path / "sweep")
    md = render_markdown(analyse_study(training, episodes), "$runs")
    header, _, new, old = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert header.endswith("| Q − MC return | Q / MC return | attack drop | attack search |")
    assert new.endswith(
        f"| {run['q_bias']:+.2f} | {run['q_bias_ratio']:.2f} | {run['attack_drop']:+.0f} | exhaustive |"
    )
    assert old.endswith("| – | – | – | – |")
    assert not torch.isnan(torch.tensor(run["q_bias"]))
