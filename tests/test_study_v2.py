"""The second edition's scripts (docs/results/hopper-v4) end to end on tiny runs.

In its own file so that the suite's xdist workers (``--dist loadfile``) run it beside test_report.py.
"""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from torchrl_robust.evaluation.record import record_sweep

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_second_edition_scripts_train_record_evaluate_and_report(tmp_path):
    """The second edition: train.sh jobs and a judge, their record, reproduce.sh eval, record, report."""
    v2 = ROOT / "docs" / "results" / "hopper-v4"
    env = {
        **os.environ,
        "WANDB_MODE": "disabled",
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        "OUT": str(tmp_path / "out"),
        "RECORD": str(tmp_path / "record"),
        "EVAL": str(tmp_path / "eval"),
        "REPORT": str(tmp_path / "report"),
        "TRAIN_OVERRIDES": "train.total_frames=300 train.init_random_frames=150 train.eval_every=0 "
        "train.eval_episodes=1 train.checkpoint_every=300 optim.batch_size=16 env.max_episode_steps=30",
        # each grid job in its multirun's own process, not a joblib worker that imports torch again, and no
        # sweep figures: the launcher and the figures have their own tests (test_evaluation.py); here the
        # script's logic (judges, groups, resume, record, report) is checked
        "EVAL_OVERRIDES": "grid.masses=[0.5,1.0] grid.frictions=[1.0] grid.episodes=2 grid.workers=1 "
        "hydra/launcher=basic hydra.callbacks.summary.plots=false",
    }

    def bash(*args, imports=False):
        # imports: every Python process prints what it imports (PYTHONPROFILEIMPORTTIME), returned too
        extra = {"PYTHONPROFILEIMPORTTIME": "1"} if imports else {}
        proc = subprocess.run(
            ["bash", *map(str, args)], env={**env, **extra}, capture_output=True, text=True, timeout=900
        )
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
        return (proc.stdout, proc.stderr) if imports else proc.stdout

    for seeds in (
        ("ddpg", 0, 1),
        ("ear_ddpg", "0,1"),  # a seed list, as for the seeds left over from a lost job
        ("judge_ddpg", 100, 100),
        ("judge_td3", 100, 100),
        ("ar_ddpg_1_author", 0, 0),  # the paper's own settings: their own group, recorded and reported apart
    ):
        bash(v2 / "train.sh", *seeds)
    record = tmp_path / "record"
    # train.sh trains at the defaults of its time (+preset=defaults_v2), not today's: the record rebuilds
    saved = OmegaConf.load(tmp_path / "out" / "train" / "ear_ddpg" / "seed-1" / "config.yaml")
    assert (saved.env.reward_scale, saved.network.critic_activation, saved.network.critic_layer_norm) == (
        0.01, "silu", True)  # fmt: skip
    assert saved.network.critic_cells == [64, 64] and saved.train.init_random_frames == 150  # the test's own
    # as train.sh says, each group recorded on its own (in-process: record_sweep is the CLI's body)
    assert record_sweep(tmp_path / "out" / "train", record / "train", training=True) == [
        "ddpg/seed-0", "ddpg/seed-1", "ear_ddpg/seed-0", "ear_ddpg/seed-1"]  # fmt: skip
    record_sweep(tmp_path / "out" / "judges", record / "judges" / "train", training=True)
    assert record_sweep(tmp_path / "out" / "train-author", record / "author" / "train", training=True) == [
        "ar_ddpg_1_author/seed-0"]  # fmt: skip
    assert sorted(p.name for p in (record / "train" / "ear_ddpg").glob("seed-*")) == ["seed-0", "seed-1"]
    for stage in ("eval", "record", "report"):
        bash(v2 / "reproduce.sh", stage)
    # a later session, whose $EVAL is gone: every job starts from its recorded grid.json, nothing is redone
    shutil.rmtree(tmp_path / "eval")
    again, imported = bash(v2 / "reproduce.sh", "eval", imports=True)
    assert again.count("already evaluated (resume)") == 3 * 2 and "evaluated in" not in again
    # finding its work done, no job imported torch: the resume check and the summaries read files only
    assert not re.search(r"\|\s+torch$", imported, re.M) and re.search(r"\|\s+hydra$", imported, re.M)
    summaries = {p: p.stat().st_mtime_ns for p in (tmp_path / "eval").rglob("summary.*")}
    only = bash(v2 / "reproduce.sh", "eval", "ear_ddpg")  # a session's new setting alone
    assert only.count("already evaluated (resume)") == 2 and "mass_friction/ddpg/" not in only
    # and a summary whose jobs' files did not change is not rebuilt
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "eval").rglob("summary.*")} == summaries
    bash(v2 / "reproduce.sh", "record")  # and recording that again keeps every recorded file
    assert sorted(p.name for p in (record / "mass_friction" / "ear_ddpg").iterdir()) == [
        ".hydra",
        "grid.csv",
        "grid.json",
    ]
    results = json.loads((tmp_path / "report" / "results.json").read_text())
    assert len(results["run_checks"]) == 4  # the judge is no run of the study
    judge = str(_choose_judges().choose(record / "judges" / "train")["DDPG"])  # as the rule chose it
    assert judge.endswith(("judge_ddpg/seed-100", "judge_td3/seed-100"))
    for checks in results["run_checks"].values():
        assert checks["judge"] == judge and checks["judge_attack_drop"] is not None
    pairs = {(c["first"], c["second"]) for c in results["comparisons"]}
    assert pairs == {("EAR-DDPG", "DDPG")} and {c["family"] for c in results["comparisons"]} == {7}
    assert {t["difference"] for c in results["comparisons"] for t in c["runs_needed"]} == {100, 200, 300}
    md = (tmp_path / "report" / "results.md").read_text()
    assert "EAR-DDPG − AR-DDPG (1:1)" in md.split("Planned, without runs")[1]  # named as not run yet
    for heading in (
        "Planned comparisons",
        "Aggregates over runs",
        "Gait at nominal dynamics",
        "judge_attacked",
        "What a bigger budget buys",  # reproduce.sh's --budget-targets 100 200 300
    ):
        assert heading in md, heading
    # the author group: evaluated with the DDPG family's judge, recorded under record/author/, its own report
    assert sorted(p.name for p in (record / "author" / "mass_friction").iterdir()) == ["ar_ddpg_1_author"]
    author = json.loads((tmp_path / "report" / "author" / "results.json").read_text())
    assert [c["judge"] for c in author["run_checks"].values()] == [judge]
    assert author["comparisons"] == [] and list(author["per_algorithm"]) == ["AR-DDPG (1:1)"]
    assert "EAR-DDPG − AR-DDPG (1:1)" in (tmp_path / "report" / "author" / "results.md").read_text()


def test_training_cost_of_seed_stacked_runs_counts_each_job_once_and_shows_s():
    """The committed record: DDPG trained as one S = 8 job, EAR-DDPG as two S = 3 jobs and one S = 2."""
    from torchrl_robust.evaluation.analysis import analyse_study
    from torchrl_robust.evaluation.render import render_markdown
    from torchrl_robust.evaluation.study import load_training, stack_size

    training = load_training(ROOT / "docs/results/hopper-v4/record/train")
    by_label = {lb: [r for r in training if r["label"] == lb] for lb in ("DDPG", "EAR-DDPG")}
    sizes = {lb: {stack_size(r) for r in runs} for lb, runs in by_label.items()}
    assert sizes == {"DDPG": {8}, "EAR-DDPG": {2, 3}}
    timing = analyse_study(training, []).timing
    for lb, runs in by_label.items():
        # the seeds of one job share its time (later seed groups of a setting reuse its job folder)
        jobs = {}
        for r in runs:
            jobs[r["seed_stack"]["job_dir"], tuple(r["seed_stack"]["seeds"])] = r["train_time_s"]
        assert len(jobs) < len(runs)
        assert timing[lb]["train_hours"] == pytest.approx(sum(jobs.values()) / 3600)
    md = render_markdown(analyse_study(training, []), "$training_cost")
    (ddpg,) = [ln for ln in md.splitlines() if ln.startswith("| DDPG |")]
    assert ddpg.split(" | ")[2] == "8" and "seeds per job (S)" in md and "same S" in md


def _choose_judges():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "choose_judges", ROOT / "docs/results/hopper-v4/choose_judges.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


UNFINISHED = "unfinished"  # a judge run without a result.json


@pytest.mark.parametrize(
    ("ddpg_ratio", "td3_ratio", "expected"),
    [
        (9.0, 2.5, ("TD3", "TD3")),  # DESIGN's example: m = 2.2 against 0.92
        (3.0, 2.5, ("DDPG", "TD3")),  # neither is twice as well calibrated: each keeps its own
        (1.2, 9.0, ("DDPG", "DDPG")),  # the other way round
        (0.1, 1.5, ("TD3", "TD3")),  # underestimation counts as much as overestimation
        (None, 2.5, ("TD3", "TD3")),  # an unknown ratio is the worst calibration
        (9.0, UNFINISHED, (None, None)),  # the rule compares the two: no judge before both are known
        (UNFINISHED, 2.5, (None, None)),
    ],
)
def test_judge_choice_follows_the_rule_fixed_in_design(tmp_path, ddpg_ratio, td3_ratio, expected):
    choose_judges = _choose_judges()
    for family, ratio in (("DDPG", ddpg_ratio), ("TD3", td3_ratio)):
        run = tmp_path / choose_judges.JUDGES[family]
        run.mkdir(parents=True)
        if ratio != UNFINISHED:
            (run / "result.json").write_text(json.dumps({"final_q_bias_ratio": ratio}))
    chosen = choose_judges.choose(tmp_path)
    want = {
        fam: judge and tmp_path / choose_judges.JUDGES[judge] for fam, judge in zip(("DDPG", "TD3"), expected)
    }
    assert chosen == want
    printed = subprocess.run(
        [sys.executable, ROOT / "docs/results/hopper-v4/choose_judges.py", tmp_path],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert printed.stdout.split() == [str(want[f]) if want[f] else "-" for f in ("DDPG", "TD3")]
    assert printed.stderr.count("judge ") == 2 and ("not finished" in printed.stderr) == (None in expected)


def test_runs_table_of_the_record_shows_each_runs_gait_and_judge_checks():
    """The per-run table carries gait, the judge's calibration and its drop, as each grid.json has them."""
    from torchrl_robust.evaluation.analysis import analyse_study
    from torchrl_robust.evaluation.render import render_markdown
    from torchrl_robust.evaluation.study import load_episodes, load_training

    record = ROOT / "docs/results/hopper-v4/record"
    training = load_training(record / "train")
    actions = load_episodes(record / "action_perturbation")
    analysis = analyse_study(training, [], actions)
    md = render_markdown(analysis, "$runs")
    lines = [ln.strip("|").split(" | ") for ln in md.splitlines() if ln.startswith("| ")]
    header, rows = [c.strip() for c in lines[0]], {(r[0].strip(), int(r[1])): r for r in lines[1:]}
    col = {name: header.index(name) for name in ("gait", "judge Q / MC return", "judge attack drop")}
    # each run's evaluation entry, found by its recorded run folder
    evaluated = {}
    for path in (record / "action_perturbation").glob("*/grid.json"):
        for entry in json.loads(path.read_text())["runs"]:
            evaluated[(ROOT / entry["run"]["run_dir"]).resolve()] = entry["run"]  # relative to the repo
    assert len(rows) == len(training) >= 11
    gaits = {}
    for r in training:
        row, run = rows[r["label"], r["seed"]], evaluated.get(Path(r["run_dir"]).resolve())
        if run is None:  # trained, not evaluated yet: nothing to show
            assert [row[col[c]].strip() for c in col] == ["–", "–", "–"]
            continue
        assert row[col["judge Q / MC return"]].strip() == f"{run['judge_q_bias_ratio']:.2f}"
        assert row[col["judge attack drop"]].strip() == f"{run['judge_attack_drop']:+.0f}"
        gaits.setdefault(r["label"], []).append(row[col["gait"]].strip())
    # the per-run labels add up to the gait table's counts
    gait_md = render_markdown(analysis, "$gait")
    for label, labels in gaits.items():
        (line,) = [ln for ln in gait_md.splitlines() if ln.startswith(f"| {label} |")]
        counts = [int(c) for c in line.strip("|").split(" | ")[2:5]]
        assert counts == [labels.count(g) for g in ("hops", "stands", "falls")], label
    assert gaits["DDPG"].count("stands") == 7  # as DESIGN.md's first reads say


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("ear_ddpg", "5", "3"), "first seed 5 is after last seed 3"),
        (("ear_ddpg", "3,x"), "bad seed list '3,x'"),
        (("ear_ddpg", "3,7", "9"), "bad seed list '3,7 9'"),
        (("ear_ddpg", "3"), "last seed"),
        (("ear_dpg", "0", "1"), "unknown setting 'ear_dpg'"),
    ],
)
def test_train_sh_rejects_bad_seeds_and_settings_before_training(tmp_path, args, message):
    """A mistyped job line fails at once, naming what is wrong, and writes nothing."""
    script = ROOT / "docs" / "results" / "hopper-v4" / "train.sh"
    env = {**os.environ, "OUT": str(tmp_path / "out")}
    proc = subprocess.run(["bash", str(script), *args], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and message in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("eval", "ear_dpg"), "setting 'ear_dpg' has no recorded runs in"),
        (("eval", "ddpg", "td3_author"), "setting 'td3_author' has no recorded runs in"),
        (("report", "ddpg"), "settings (ddpg) are for the eval stage only, not 'report'"),
    ],
)
def test_reproduce_sh_rejects_settings_it_cannot_evaluate_before_any_work(tmp_path, args, message):
    """`reproduce.sh eval <setting>...` names a mistyped or unrecorded setting, and evaluates nothing."""
    script = ROOT / "docs" / "results" / "hopper-v4" / "reproduce.sh"
    env = {**os.environ, "EVAL": str(tmp_path / "eval"), "REPORT": str(tmp_path / "report")}
    proc = subprocess.run(["bash", str(script), *args], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and message in proc.stderr
    if args[0] == "eval":  # and lists the settings that can be evaluated
        listed = set(proc.stderr.split("recorded: ")[1].split())
        groups = (script.parent / "record" / "train", script.parent / "record" / "author" / "train")
        assert listed == {p.name for g in groups if g.is_dir() for p in g.iterdir() if p.is_dir()}
    assert not list(tmp_path.iterdir())


def test_training_cost_names_its_two_tables_apart_when_one_machine_was_measured():
    """The runs' own table and the one-machine benchmark sit under one heading, each named first."""
    from torchrl_robust.evaluation.analysis import analyse_study
    from torchrl_robust.evaluation.render import render_markdown
    from torchrl_robust.evaluation.study import load_training

    record = ROOT / "docs/results/hopper-v4/record"
    training = load_training(record / "train")
    bench = json.loads((record / "cost_same_vm.json").read_text())
    md = render_markdown(analyse_study(training, [], cost_benchmark=bench), "$training_cost")
    assert "\n## Training cost\n\n**From the study's own runs**" in md
    own, one_machine = md.index("| DDPG | 8 |"), md.index("**On one machine**")
    assert own < one_machine and "The runs above" in md[one_machine:]
    # without a one-machine measurement the section keeps the heading the first edition was published with
    alone = render_markdown(analyse_study(training, []), "$training_cost")
    assert "\n## Training cost (Table-1 style, from the study's own runs)\n\n|" in alone
    assert "On one machine" not in alone


@pytest.mark.slow  # the report's bootstraps and power searches over the whole record: ~3 min of one core
def test_committed_second_edition_report_is_what_its_record_gives(tmp_path):
    """The committed results.{md,json} and summaries are `reproduce.sh report` of the record beside them."""
    study = ROOT / "docs" / "results" / "hopper-v4"
    env = {
        **os.environ,
        "WANDB_MODE": "disabled",
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        "REPORT": str(tmp_path),
        "REPORT_PLOTS": "0",  # the figures are not compared; the tables and the JSON are
    }
    proc = subprocess.run(
        ["bash", str(study / "reproduce.sh"), "report"], env=env, capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert not list(tmp_path.glob("*.png"))
    summaries = ("summary_training.csv", "summary_mass_friction.csv", "summary_action_perturbation.csv")
    # the 64-64 study, and the paper's own settings reported apart from record/author/
    for committed_dir, fresh_dir in ((study, tmp_path), (study / "author", tmp_path / "author")):
        for name in ("results.md", *summaries):
            assert (fresh_dir / name).read_text() == (committed_dir / name).read_text(), committed_dir / name
        committed = json.loads((committed_dir / "results.json").read_text())
        fresh = json.loads((fresh_dir / "results.json").read_text())
        assert fresh["plots"] == [] and committed["plots"]  # the committed report has its figures
        assert {**fresh, "plots": committed["plots"]} == committed


def test_second_edition_readme_says_where_intervals_and_tests_disagree():
    """The worst-cell intervals that exclude 0 beside p > 0.05, and Holm over every pair and score."""
    from torchrl_robust.evaluation.render import _disagrees

    study = ROOT / "docs" / "results" / "hopper-v4"
    comparisons = json.loads((study / "results.json").read_text())["comparisons"]
    text = " ".join((study / "README.md").read_text().split())
    marked = [c for c in comparisons if _disagrees(c)]
    assert [c["metric"] for c in marked] == ["worst_cell", "worst_cell"]
    ps = " and ".join(f"{c['p_permutation']:.3f}".rstrip("0") for c in marked)
    assert f"Both worst-cell intervals above exclude 0 while their permutation p is above 0.05 ({ps})" in text
    assert all(c["p_permutation"] > 0.05 and (c["ci_low"] > 0 or c["ci_high"] < 0) for c in marked)
    pairs, scores = (
        len({(c["first"], c["second"]) for c in comparisons}),
        len({c["metric"] for c in comparisons}),
    )
    assert f"over all {pairs * scores} tests ({pairs} pairs × {scores} scores" in text
    assert min(c["p_holm_all_scores"] for c in comparisons) == 1.0 and "every p is 1.00" in text
    assert (study / "results.md").read_text().count(" †") == len(marked) + 1  # the rows and the note


def test_second_edition_readme_prose_numbers_are_the_reports():
    """The front page's sentences state what results.json, author/results.json and the record give."""
    import statistics

    from torchrl_robust.evaluation.analysis import GAIT_MIN_LENGTH, GAIT_MIN_RETURN_PER_STEP, gait_of

    study = ROOT / "docs" / "results" / "hopper-v4"
    results = json.loads((study / "results.json").read_text())
    author = json.loads((study / "author" / "results.json").read_text())
    text = " ".join((study / "README.md").read_text().split())

    def runs(label):  # seed, scores, gait, checks of each run of one label, by seed
        keys = sorted(
            (k for k in results["scores"] if k.split("|")[0] == label), key=lambda k: int(k.split("=")[1])
        )
        return [
            (int(k.split("=")[1]), results["scores"][k], results["nominal_gait"][k], results["run_checks"][k])
            for k in keys
        ]

    def span(values, fmt=".0f"):
        return f"{min(values):{fmt}}-{max(values):{fmt}}"

    for gait in results["nominal_gait"].values():  # the gait field is the study's rule
        assert gait["gait"] == gait_of(gait)
    rule = f"a mean nominal episode of {GAIT_MIN_LENGTH} steps or more at over {GAIT_MIN_RETURN_PER_STEP:.0f}"
    assert f"{rule} per step" in text
    # EAR-DDPG's hoppers: their nominal returns, the DDPG family's best
    ear_ddpg = runs("EAR-DDPG")
    hops = [r for r in ear_ddpg if r[2]["gait"] == "hops"]
    assert (
        f"{len(hops)} hop (nominal {hops[0][1]['nominal']:.0f} and {hops[1][1]['nominal']:.0f}, the" in text
    )
    ddpg_family = [r for lb in ("DDPG", "AR-DDPG (10:1)", "AR-DDPG (1:1)", "EAR-DDPG") for r in runs(lb)]
    best = sorted((r[1]["nominal"] for r in ddpg_family), reverse=True)[:2]
    assert sorted(r[1]["nominal"] for r in hops) == sorted(best)  # "the DDPG family's best"
    # TD3: how its runs move, how many hop and fall, and what the attacks take off them
    td3 = runs("TD3")
    td3_hops = [r for r in td3 if r[2]["gait"] == "hops"]
    td3_falls = [r for r in td3 if r[2]["gait"] == "falls"]
    ((seed, scores, _, checks),) = td3_hops
    assert (
        f"TD3's {len(td3)} runs all move at {span([r[2]['return_per_step'] for r in td3], '.1f')} per step"
        in text
    )
    assert (
        f"1 hops (seed {seed}, nominal {scores['nominal']:.0f}) and {len(td3_falls)} fall after "
        f"{span([r[2]['episode_length'] for r in td3_falls])} steps" in text
    )
    assert (
        f"{checks['attack_drop']:.0f} (own critic) and {checks['judge_attack_drop']:.0f} (judge) off the one "
        "that hops" in text
    )
    # EAR-TD3's hoppers: their nominal ranks in the TD3 family, grid means, and the attacks' drops
    td3_family = [r for lb in ("TD3", "AR-TD3 (1:1)", "EAR-TD3") for r in runs(lb)]
    ranked = sorted((r[1]["nominal"] for r in td3_family), reverse=True)
    ear_td3 = runs("EAR-TD3")
    hoppers = sorted((r for r in ear_td3 if r[2]["gait"] == "hops"), key=lambda r: -r[1]["nominal"])
    fallers = [r for r in ear_td3 if r[2]["gait"] == "falls"]
    ranks = [ranked.index(r[1]["nominal"]) + 1 for r in hoppers]
    noms = [r[1]["nominal"] for r in hoppers]
    assert ranks[:2] == [1, 2] and all(4 <= k <= 20 for k in ranks[2:])  # "two highest", then "...th"
    assert (
        f"have the TD3 family's two highest nominal returns ({noms[0]:.0f} and {noms[1]:.0f}) and rank "
        f"{ranks[2]}th ({noms[2]:.0f}) and {ranks[3]}th ({noms[3]:.0f}) of its {len(td3_family)} runs" in text
    )
    assert (
        f"grid means ({span([r[1]['grid_mean'] for r in hoppers])}) are close to its fallers' "
        f"({span([r[1]['grid_mean'] for r in fallers])})" in text
    )
    own, judge = [r[3]["attack_drop"] for r in hoppers], [r[3]["judge_attack_drop"] for r in hoppers]
    assert f"off its 4 hoppers {span(own)} (own) and {span(judge)} (judge)" in text
    more = sum(j > o for o, j in zip(own, judge))
    assert f"the judge more than their own critic on {more} of the {len(hoppers)}" in text
    assert f"(Q / MC {span([r[3]['judge_q_bias_ratio'] for r in hoppers], '.2f')} on their states)" in text
    # the other robust-trained hoppers gain under the judge's attack
    assert all(r[3]["judge_attack_drop"] < 0 for r in hops)
    assert (
        f"(drops {hops[0][3]['judge_attack_drop']:.0f} and {hops[1][3]['judge_attack_drop']:.0f}; the "
        f"judge's Q / MC on their states {hops[0][3]['judge_q_bias_ratio']:.2f} and "
        f"{hops[1][3]['judge_q_bias_ratio']:.2f}" in text
    )
    medians = [
        statistics.median(r[3]["judge_q_bias_ratio"] for r in runs(lb))
        for lb in ("DDPG", "AR-DDPG (10:1)", "AR-DDPG (1:1)", "EAR-DDPG")
    ]
    assert f"against its median {span(medians, '.1f')} on the DDPG family's" in text
    ((seed, _, _, checks),) = [r for r in runs("AR-TD3 (1:1)") if r[2]["gait"] == "hops"]
    assert checks["judge_attack_drop"] < 0 < checks["attack_drop"]
    assert (
        f"AR-TD3(1:1)'s one (seed {seed}) gains {-checks['judge_attack_drop']:.0f} under it, though its own "
        f"critic's attack takes {checks['attack_drop']:.0f} off it" in text
    )
    # the author critics' calibration, and the author runs' training time in the record
    ear_q = author["run_checks"]["EAR-DDPG|seed=0"]["q_bias_ratio"]
    ar_q = author["run_checks"]["AR-DDPG (1:1)|seed=0"]["q_bias_ratio"]
    assert abs(ear_q - 1) < 0.5 < ar_q - 1  # near calibrated, and overestimating
    assert (
        f"EAR-DDPG's author critic is near calibrated (Q / MC {ear_q:.2f}), "
        f"AR-DDPG(1:1)'s overestimates ({ar_q:.2f})" in text
    )
    hours = {}
    for setting in ("ar_ddpg_1_author", "ear_ddpg_author"):
        run = json.loads(
            (study / "record" / "author" / "train" / setting / "seed-0" / "result.json").read_text()
        )
        assert run["total_frames"] == 500_000
        hours[setting] = run["train_time_s"] / 3600
    assert (
        f"took {hours['ar_ddpg_1_author']:.2f} h (AR-DDPG(1:1)) and "
        f"{hours['ear_ddpg_author']:.2f} h (EAR-DDPG) of training" in text
    )
    # two judges trained, one per family; by the rule the TD3 family's attacks every run, authors' included
    judges = study / "record" / "judges" / "train"
    assert sorted(p.name for p in judges.iterdir() if p.is_dir()) == ["judge_ddpg", "judge_td3"]
    chosen = _choose_judges().choose(judges)
    assert chosen["DDPG"] == chosen["TD3"] == judges / "judge_td3" / "seed-100"
    used = {c["judge"] for report in (results, author) for c in report["run_checks"].values()}
    assert used == {"docs/results/hopper-v4/record/judges/train/judge_td3/seed-100"}
    assert (
        "two judge critics, one per family; by DESIGN.md's judge rule "
        "the TD3 family's judge attacks every run" in text
    )
    # under-trained against the field: the front page's reference numbers, and this study's gait counts
    front = " ".join((ROOT / "README.md").read_text().split())
    field = re.search(r"the TD3 paper's own curves reach .+? at 1M", front).group(0)
    assert field in text
    gaits = [g["gait"] for g in results["nominal_gait"].values()]
    assert (
        f"Of this study's {len(gaits)} policies, {gaits.count('stands')} stand (about 1 per step, the alive "
        f"bonus, so about 1000 an episode) and {gaits.count('falls')} fall; {gaits.count('hops')} hop."
        in text
    )
