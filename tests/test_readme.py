import json
import re
import statistics
from pathlib import Path

from conftest import main_job_time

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
    # the default suite leaves out the slow set, which CI runs right after it in the same environment
    assert install_and_test.endswith('-m "not slow"')
    text = (ROOT / "README.md").read_text()
    slow_set = re.search(r"then the slow set.*?```bash\n(.*?)\n```", text, re.S).group(1)
    lines = ci.splitlines()
    assert "-m slow" in slow_set and lines[lines.index(install_and_test) + 1] == slow_set
    assert slow_set in (ROOT / "docs" / "getting-started.md").read_text()  # the site names it too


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
    rate, hours = main_job_time()
    comment = " ".join(
        line for line in (ROOT / "README.md").read_text().splitlines() if line.startswith(("#    ", "# 1."))
    )
    assert f"{rate:.1f} s / 1k learning frames" in comment
    assert f"about {round(hours)} h" in comment


def test_readmes_reference_parity_rows_are_the_generated_ones():
    """The README's side-by-side table is benchmarks/reference_parity/results.md's, row for row."""
    generated = (ROOT / "benchmarks" / "reference_parity" / "results.md").read_text().splitlines()
    rows = [line for line in generated if line.startswith("| TD3 |") or line.startswith("| DDPG |")]
    readme = (ROOT / "README.md").read_text().splitlines()
    assert rows and all(row in readme for row in rows)


def test_readmes_reference_parity_prose_is_the_generated_curves():
    """The sentences under the table: when each side first hopped, how seed 0 ended, its 100k return."""
    runs = json.loads((ROOT / "benchmarks" / "reference_parity" / "results.json").read_text())["runs"]
    curve = {(r["impl"], r["algo"], r["seed"]): r["curve"] for r in runs}
    assert sorted(k for k in curve if k[1] == "td3") == [(impl, "td3", s) for impl in ("project", "sb3")
                                                         for s in (0, 1, 2)]  # fmt: skip

    def first_hop(c):  # the studies' rule, on one evaluation's mean episode
        return next(
            (x["frames"] for x in c if x["episode_length"] > 500 and x["return"] / x["episode_length"] > 2),
            None,
        )

    text = " ".join((ROOT / "README.md").read_text().split())
    sb3 = [first_hop(curve[("sb3", "td3", s)]) // 1000 for s in (0, 1)]
    assert (
        "SB3's first evaluation that hops (episodes over 500 steps at over 2 a step) came at "
        f"{sb3[0]}k and {sb3[1]}k frames (seeds 0 and 1; seed 2 not by 300k" in text
    )
    assert first_hop(curve[("sb3", "td3", 2)]) is None
    last = curve[("sb3", "td3", 2)][-1]["episode_length"]
    assert f"seed 2 not by 300k, ending with episodes of about {round(last, -2):.0f} steps" in text
    assert first_hop(curve[("project", "td3", 0)]) is None
    ours = [first_hop(curve[("project", "td3", s)]) // 1000 for s in (2, 1)]
    assert f"the project's at {ours[0]}k (seed 2) and {ours[1]}k (seed 1) and not by 300k (seed 0" in text
    ours = curve[("project", "td3", 0)]
    assert f"episodes of about {round(ours[-1]['episode_length'], -2):.0f} steps" in text
    assert f"seed-0 return at 100k, {ours[9]['return']:.0f}," in text and ours[9]["frames"] == 100_000
    # "calibrated at 300k": both sides' median Q/MC within 20% of 1
    table = json.loads((ROOT / "benchmarks" / "reference_parity" / "results.json").read_text())["summary"][
        "table"
    ]
    last = next(r for r in table if r["algo"] == "td3" and r["frames"] == 300_000)
    assert all(0.8 <= last[side]["q_bias_ratio_median"] <= 1.2 for side in ("project", "sb3"))
    # "inside SB3's interval at every mark and its mean passes 2,000 at 300k; two of three seeds hop on
    # each side"
    td3 = [r for r in table if r["algo"] == "td3"]
    assert len(td3) == 3 and all(r["sb3"]["ci"][0] <= r["project"]["mean"] <= r["sb3"]["ci"][1] for r in td3)
    assert last["project"]["mean"] > 2000 and last["project"]["hops"] == last["sb3"]["hops"] == 2
    assert "inside SB3's interval at every mark and its mean passes 2,000 at 300k; two of three seeds" in text
    defaults = " ".join((ROOT / "docs" / "guide" / "defaults.md").read_text().split())
    assert f"mean {last['project']['mean']:,.0f} at 300k" in defaults and "(3 seeds a side;" in defaults


def test_readmes_main_job_sentence_is_the_record():
    """The front page's main-job sentence, rebuilt from record_main's result.json and metrics.csv (not
    from main_job.json, which the learning README's table must equal line for line), and issue 33's
    verdict on it once every setting has its three seeds."""
    learning = ROOT / "docs" / "results" / "learning"
    data = json.loads((learning / "main_job.json").read_text())
    page = (learning / "README.md").read_text()
    assert data["markdown"] and all(line in page for line in data["markdown"])
    text = " ".join((ROOT / "README.md").read_text().split())
    excluding, verdicts, drops, fallers = 0, [], [], []
    for setting, label in (("ear_ddpg", "EAR-DDPG"), ("ar_ddpg_1", "AR-DDPG(1:1)")):
        parts, hops, moves, ratios = [], 0, [], []
        runs = sorted((learning / "record_main" / setting).glob("seed-*"), key=lambda p: int(p.name[5:]))
        assert runs, setting
        for run in runs:
            result = json.loads((run / "result.json").read_text())
            assert result["status"] == "complete" and result["frames"] == 300_000
            rows = [ln.split(",") for ln in (run / "metrics.csv").read_text().splitlines()[1:]]
            length = next(
                float(v) for f, k, v in rows if int(f) == result["frames"] and k == "eval/episode_length"
            )
            ret, per_step = result["final_eval_return"], result["final_eval_return"] / length
            gait = "hops" if length > 500 and per_step > 2 else ("stands" if length > 500 else "falls")
            hops += gait == "hops"
            lo, hi = result["final_attack_drop_ci"]
            parts.append(
                f"seed {result['seed']}: {ret:,.0f} ({gait}: {length:.0f} steps at {per_step:.2f} a step), "
                f"Q/MC {result['final_q_bias_ratio']:.2f}, attack drop {result['final_attack_drop']:+.0f} "
                f"[{lo:+.0f}, {hi:+.0f}]"
            )
            moves.append(f"{ret:,.0f} → {result['final_eval_return_vertex_adversary']:,.0f}")
            excluding += lo > 0 or hi < 0
            ratios.append(result["final_q_bias_ratio"])
            drops.append(result["final_attack_drop"])
            if setting == "ear_ddpg" and gait != "hops":
                fallers.append((ret, length))
        assert f"{label} {hops} of {len(runs)} hop ({'; '.join(parts)})" in text, label
        # "The own-critic attack at α = 0.1 moves the returns EAR-DDPG a → b, c → d and e → f, ..."
        listed = moves[0] if len(moves) == 1 else ", ".join(moves[:-1]) + " and " + moves[-1]
        assert f"{label} {listed}" in text, label
        verdicts.append((label, hops, len(runs), statistics.median(ratios)))
    negative = sum(d < 0 for d in drops)
    assert f"{negative} of the {len(drops)} drops are negative" in text
    if excluding == 0:
        assert "no run's paired interval excludes 0" in text
    if all(n >= 3 for _, _, n, _ in verdicts):
        # the learning README's verdict paragraph, from the same runs
        prose = " ".join(page.split())
        for label, h, n, q in verdicts:
            assert f"{label} ({h} of {n} hop, median Q/MC {q:.2f}" in prose, label
        assert f"{negative} of the {len(drops)} are negative" in prose
        lengths = sorted(length for _, length in fallers)
        per_step = sorted(ret / length for ret, length in fallers)
        falls = f"fall after {lengths[0]:.0f}-{lengths[-1]:.0f} steps"
        assert f"({per_step[0]:.2f}-{per_step[-1]:.2f} a step) and {falls}" in prose
        met = all(h >= 2 and q <= 2 for _, h, _, q in verdicts)
        each = "; ".join(f"{label}: {h} of {n} hop, median Q/MC {q:.2f}" for label, h, n, q in verdicts)
        target = "Issue 33's target (at least 2 of 3 seeds hop in each, median Q/MC ≤ 2)"
        assert f"{target} is {'met' if met else 'not met'}: {each}." in text
    else:
        assert "waits on the third seed of each" in text


def test_learning_readmes_noise_rung_paragraphs_are_the_records():
    """The noise rung's table (noise_job.json's lines), its per-seed sentence beside the main job's
    EAR-DDPG at the same seeds, and the hop counts over every mark, rebuilt from both records."""
    import sys

    learning = ROOT / "docs" / "results" / "learning"
    sys.path.insert(0, str(learning))
    try:
        from pilot_table import gaits_by_mark
    finally:
        sys.path.pop(0)
    page = (learning / "README.md").read_text()
    data = json.loads((learning / "noise_job.json").read_text())
    assert all(line in page for line in data["markdown"])
    prose = " ".join(page.split())

    def runs(setting_dir, seeds=None):
        out = []
        for run in sorted(setting_dir.glob("seed-*"), key=lambda p: int(p.name[5:])):
            result = json.loads((run / "result.json").read_text())
            if seeds is not None and result["seed"] not in seeds:
                continue
            assert result["status"] == "complete" and result["frames"] == 300_000
            rows = [ln.split(",") for ln in (run / "metrics.csv").read_text().splitlines()[1:]]
            length = next(float(v) for f, k, v in rows if int(f) == 300_000 and k == "eval/episode_length")
            ret = result["final_eval_return"]
            per_step = ret / length
            gait = "hops" if length > 500 and per_step > 2 else ("stands" if length > 500 else "falls")
            marks = gaits_by_mark(run / "metrics.csv")
            assert len(marks.replace(" ", "")) == 15, run  # every 20k mark to 300k, none lost to the resume
            out.append({
                "seed": result["seed"], "gait": gait, "marks": marks, "q": result["final_q_bias_ratio"],
                "text": f"seed {result['seed']}: {ret:,.0f} ({gait}: {length:.0f} steps at {per_step:.2f} a "
                        f"step), Q/MC {result['final_q_bias_ratio']:.2f}, marks `{marks}`",
            })  # fmt: skip
        return out

    noise = runs(learning / "record_noise" / "ear_ddpg_protagonist")
    seeds = {r["seed"] for r in noise}
    main = runs(learning / "record_main" / "ear_ddpg", seeds)
    assert len(noise) == len(main) == 2
    for placement, rs in (
        ("with the noise on the protagonist's action, ", noise),
        ("with it on the executed mix, ", main),
    ):
        hops = sum(r["gait"] == "hops" for r in rs)
        assert f"{placement}{hops} of {len(rs)}" in prose, placement
        assert "; ".join(r["text"] for r in rs) in prose, placement
    marks_hop = [sum(r["marks"].count("h") for r in rs) for rs in (noise, main)]
    on_actor, on_mix = marks_hop
    assert (
        f"{on_actor} of 30 evaluations hop with the noise on the protagonist's action and {on_mix} of 30"
        in prose
    )
    qs = sorted(r["q"] for r in noise + main)
    assert f"(Q/MC {qs[0]:.2f}–{qs[-1]:.2f})" in prose
    # the main job's three seeds a side, over every mark; most hopping in the last five marks (100k)
    counts = {}
    for setting in ("ar_ddpg_1", "ear_ddpg"):
        rs = runs(learning / "record_main" / setting)
        counts[setting] = sum(r["marks"].count("h") for r in rs), 15 * len(rs)
        late = sum(r["marks"].split()[-1].count("h") for r in rs)
        assert late > counts[setting][0] / 2, setting
    assert f"three seeds, {counts['ar_ddpg_1'][0]} of {counts['ar_ddpg_1'][1]} evaluations hop, and " in prose
    assert f"{counts['ear_ddpg'][0]} of {counts['ear_ddpg'][1]} of the main job's EAR-DDPG do" in prose
    late_noise = sum(r["marks"].split()[-1].count("h") for r in noise)
    assert late_noise > marks_hop[0] / 2
    front = " ".join((ROOT / "README.md").read_text().split())
    ar, ear = counts["ar_ddpg_1"], counts["ear_ddpg"]
    assert f"{ar[0]} of {ar[1]} evaluations hop in AR-DDPG(1:1) and {ear[0]} of {ear[1]} in EAR-DDPG" in front
    assert f"hops at {on_actor} of 30 marks against {on_mix} of 30 for the main job's EAR-DDPG" in front


def test_benchmarks_readmes_cost_table_and_its_prose_are_the_jsons():
    """benchmarks/README.md's table at today's defaults is results_hopper_cpu.json's, and its prose's
    ratios are the two JSONs' (today's defaults against results_hopper_cpu_defaults_v2.json)."""
    text = (ROOT / "benchmarks" / "README.md").read_text()
    new = {
        r["case"]: r
        for r in json.loads((ROOT / "benchmarks" / "results_hopper_cpu.json").read_text())["rows"]
    }
    old = json.loads((ROOT / "benchmarks" / "results_hopper_cpu_defaults_v2.json").read_text())["rows"]
    old = {r["case"]: r for r in old}
    for r in new.values():
        cells = f"| {r['sec_per_1k_median']:.2f} ({r['sec_per_1k_min']:.2f}–{r['sec_per_1k_max']:.2f}) | "
        assert cells + f"{r['ratio_to_ar_1_extra']:.2f} | {r['ratio_to_ddpg']:.2f} |" in text, r["case"]
    ratios = [new[c]["sec_per_1k_median"] / old[c]["sec_per_1k_median"] for c in old if c != "floor"]
    prose = " ".join(text.split())
    assert f"{min(ratios):.2f}× to {max(ratios):.2f}× as much per step" in prose
    floor = new["floor"]["sec_per_1k_median"] / old["floor"]["sec_per_1k_median"]
    assert f"the hand-written floor {floor:.2f}×" in prose
    assert f"DDPG / floor {new['ddpg']['ratio_to_floor']:.2f}" in prose
    _, hours = main_job_time()
    assert (
        f"takes about {round(hours)} h on one core" in prose
        and f"EAR-DDPG / AR-DDPG 1:1 is {new['ear']['ratio_to_ar_1_extra']:.2f}" in prose
    )


def test_benchmarks_readmes_seed_stacking_table_at_the_defaults_is_the_json():
    """The seed-stacking table at today's defaults and its prose are results_seeds_defaults_hopper_cpu.json's,
    measured at today's composed defaults."""
    text = (ROOT / "benchmarks" / "README.md").read_text()
    data = json.loads((ROOT / "benchmarks" / "results_seeds_defaults_hopper_cpu.json").read_text())
    main_job_time()  # results_hopper_cpu.json ran at today's defaults, and this JSON at the same
    defaults = json.loads((ROOT / "benchmarks" / "results_hopper_cpu.json").read_text())
    assert data["meta"]["settings"] == defaults["meta"]["settings"]
    rows = {r["case"]: r for r in data["rows"]}
    for r in rows.values():
        gain = f"**{r['gain_over_single_seed']:.2f}**" if r["gain_over_single_seed"] else "–"
        cells = f"| {r['sec_per_1k_median']:.2f} ({r['sec_per_1k_min']:.2f}–{r['sec_per_1k_max']:.2f}) | "
        assert cells in text and f"| {r['seed_steps_per_s']:.0f} | {gain} |" in text, r["case"]
    prose = " ".join(text.split())
    assert (
        f"three EAR-DDPG seeds in one process make {rows['ear/s3']['gain_over_single_seed']:.2f}× the "
        f"seed-steps of one, three AR-DDPG seeds {rows['ar_1_extra/s3']['gain_over_single_seed']:.2f}×"
    ) in prose
    old = {r["case"]: r for r in defaults["rows"]}
    slower = [
        old[c]["sec_per_1k_median"] / rows[c]["sec_per_1k_median"] for c in ("ear", "ar_1_extra", "floor")
    ]
    assert f"ran {min(slower):.2f}–{max(slower):.2f}× slower" in prose


def test_benchmarks_readmes_after_the_levers_sentence_is_the_json():
    """The end-to-end ratios to SB3 after the update levers are results_sb3_hopper_cpu_levers.json's."""
    rows = {
        r["case"]: r
        for r in json.loads((ROOT / "benchmarks" / "results_sb3_hopper_cpu_levers.json").read_text())["rows"]
    }
    td3, ddpg = rows["td3"], rows["ddpg"]
    own = td3["sec_per_1k_median"] / ddpg["sec_per_1k_median"]
    prose = " ".join((ROOT / "benchmarks" / "README.md").read_text().split())
    assert (
        f"TD3 / SB3 {td3['ratio_to_sb3']:.2f}, DDPG / SB3 {ddpg['ratio_to_sb3']:.2f}, "
        f"the project's TD3 / its DDPG {own:.2f}."
    ) in prose


def test_benchmarks_readmes_update_profile_tables_are_the_jsons():
    """The update profile's tables and the TD3 / DDPG ratios under them are the two profile JSONs'."""
    text = (ROOT / "benchmarks" / "README.md").read_text()
    parts = ("sample", "loss_value", "loss_actor", "backward", "adam_critic", "adam_actor", "target", "other")
    rows = {}
    for name in ("results_profile_update_cpu.json", "results_profile_update_sac_cpu.json"):
        for r in json.loads((ROOT / "benchmarks" / name).read_text())["rows"]:
            ratio = f"{r['ratio_to_sb3']:.2f}" if r["ratio_to_sb3"] else "–"
            cells = f" | {r['ms_per_update']:.2f} | {ratio} | " + " | ".join(
                f"{r['parts_ms'][p]:.2f}" for p in parts
            )
            assert cells + " |" in text, r["case"]
            rows[r["case"]] = r
    prose = " ".join(text.split())
    before = rows["td3:algo.vmap_critics=true"]["ratio_to_sb3"]
    assert (
        f"TD3 / SB3 is {rows['td3']['ratio_to_sb3']:.2f} per update after the levers ({before:.2f} before)"
        in prose
    )
    assert f"DDPG {rows['ddpg']['ratio_to_sb3']:.2f}: issue 38's target" in prose
    drop = 1 - rows["td3"]["ms_per_update"] / rows["td3:algo.vmap_critics=true"]["ms_per_update"]
    assert f"the two levers together: TD3 −{100 * drop:.1f}%" in prose


def test_benchmarks_readmes_bound_copies_ab_is_the_json():
    """The A/B sentence's nine ratios are results_bound_ab_cpu.json's, in its order."""
    prose = " ".join((ROOT / "benchmarks" / "README.md").read_text().split())
    rows = {
        r["case"]: r["ratio"]
        for r in json.loads((ROOT / "benchmarks" / "results_bound_ab_cpu.json").read_text())["rows"]
    }
    labels = {"td3": "TD3", "ar_td3_1": "AR-TD3 1:1", "ear_td3": "EAR-TD3", "ddpg": "DDPG",
              "ar_ddpg_1": "AR-DDPG 1:1", "ear_ddpg": "EAR-DDPG", "sac": "SAC", "ar_sac_1": "AR-SAC 1:1",
              "ear_sac": "EAR-SAC"}  # fmt: skip
    assert set(rows) == set(labels)
    families = [
        ["td3", "ar_td3_1", "ear_td3"],
        ["ddpg", "ar_ddpg_1", "ear_ddpg"],
        ["sac", "ar_sac_1", "ear_sac"],
    ]
    sentence = "; ".join(", ".join(f"{labels[c]} {rows[c]:.3f}" for c in family) for family in families)
    assert f"bound / swapped, median over blocks, {sentence}." in prose


def test_benchmarks_readmes_after_the_bound_copies_prose_is_the_two_jsons():
    """The end-to-end paragraph after the bound copies: each run's medians and the per-round pairs pooled."""
    prose = " ".join((ROOT / "benchmarks" / "README.md").read_text().split())
    runs = [
        {r["case"]: r for r in json.loads((ROOT / "benchmarks" / name).read_text())["rows"]}
        for name in ("results_sb3_hopper_cpu_bound_1.json", "results_sb3_hopper_cpu_bound_2.json")
    ]
    for case, label in (("td3", "TD3 / SB3"), ("ddpg", "DDPG / SB3")):
        pairs = [
            a / b
            for run in runs
            for a, b in zip(run[case]["rounds"], run[f"sb3_{case}"]["rounds"], strict=True)
        ]
        assert len(pairs) == 7
        median = statistics.median(pairs)
        assert f"{label} {median:.2f} ({min(pairs):.2f}–{max(pairs):.2f})" in prose, label
    td3 = " and then ".join(f"{run['td3']['ratio_to_sb3']:.2f}" for run in runs)
    ddpg = " and ".join(f"{run['ddpg']['ratio_to_sb3']:.2f}" for run in runs)
    assert f"TD3 / SB3 read {td3}, DDPG / SB3 {ddpg}" in prose
    ear = " and ".join(f"{run['ear_td3']['sec_per_1k_median']:.2f}" for run in runs)
    ar = " and ".join(f"{run['ar_td3_1']['sec_per_1k_median']:.2f}" for run in runs)
    assert f"EAR-TD3 read {ear} s / 1k steps" in prose and f"AR-TD3 1:1 {ar}" in prose
    ear_ratio = sorted(run["ear_td3"]["ratio_to_sb3"] for run in runs)
    assert f"({ear_ratio[0]:.2f}–{ear_ratio[1]:.2f}× SB3's TD3)" in prose


def test_benchmarks_readmes_sb3_table_and_its_prose_are_the_json():
    """benchmarks/README.md's side-by-side with Stable-Baselines3 is results_sb3_hopper_cpu.json's."""
    text = (ROOT / "benchmarks" / "README.md").read_text()
    rows = json.loads((ROOT / "benchmarks" / "results_sb3_hopper_cpu.json").read_text())["rows"]
    rows = {r["case"]: r for r in rows}
    for r in rows.values():
        sb3 = f"{r['ratio_to_sb3']:.2f}" if r["ratio_to_sb3"] else "–"
        cells = (
            f"| {r['sec_per_1k_median']:.2f} ({r['sec_per_1k_min']:.2f}–{r['sec_per_1k_max']:.2f}) | {sb3} |"
        )
        assert cells in text, r["case"]
    prose = " ".join(text.split())
    assert f"DDPG is at SB3's speed ({rows['ddpg']['ratio_to_sb3']:.2f}×)" in prose
    assert f"TD3 is {rows['td3']['ratio_to_sb3']:.2f}× SB3's TD3" in prose
    sb3 = rows["sb3_td3"]["sec_per_1k_median"] / rows["sb3_ddpg"]["sec_per_1k_median"]
    own = rows["td3"]["sec_per_1k_median"] / rows["ddpg"]["sec_per_1k_median"]
    assert f"SB3's TD3 costs {sb3:.2f}× its DDPG, the project's {own:.2f}× its own" in prose
    defaults = json.loads((ROOT / "benchmarks" / "results_hopper_cpu.json").read_text())["rows"]
    ddpg = next(r for r in defaults if r["case"] == "ddpg")["sec_per_1k_median"]
    assert f"DDPG {rows['ddpg']['sec_per_1k_median']:.2f} here against {ddpg:.2f} there" in prose


def test_benchmarks_readmes_every_family_beside_sb3_is_the_json():
    """The one interleaved run of every family beside SB3: the table's rows, the medians and per-round pairs
    against SB3, issue 38's verdict, and the robust and SAC families' costs, all from the JSON."""
    text = (ROOT / "benchmarks" / "README.md").read_text()
    prose = " ".join(text.split())
    rows = {
        r["case"]: r
        for r in json.loads((ROOT / "benchmarks" / "results_hopper_cpu_families_sb3.json").read_text())[
            "rows"
        ]
    }
    cost = {case: r["sec_per_1k_median"] for case, r in rows.items()}
    td3_sb3, ddpg_sb3, ar1 = cost["sb3_td3"], cost["sb3_ddpg"], cost["ar_1_extra"]
    for case, r in rows.items():
        m = cost[case]
        cells = f"| {m:.2f} ({r['sec_per_1k_min']:.2f}–{r['sec_per_1k_max']:.2f}) | {m / td3_sb3:.2f} | "
        assert cells + f"{m / ddpg_sb3:.2f} | {m / ar1:.2f} |" in text, case
    medians = {c: rows[c]["ratio_to_sb3"] for c in ("td3", "ddpg")}
    assert f"**TD3 / SB3 {medians['td3']:.2f} and DDPG / SB3 {medians['ddpg']:.2f}** (medians over" in prose
    for case, label in (("td3", "TD3 / SB3"), ("ddpg", "DDPG / SB3")):
        pairs = [a / b for a, b in zip(rows[case]["rounds"], rows[f"sb3_{case}"]["rounds"], strict=True)]
        below = sum(p <= 1 for p in pairs)
        assert (
            f"{label} {statistics.median(pairs):.2f} ({min(pairs):.2f}–{max(pairs):.2f}, {below} of "
            f"{len(pairs)} rounds ≤ 1)" in prose
        ), label
    met = all(m <= 1.0 for m in medians.values())
    assert f"is {'met' if met else 'not met'} in this run" in prose
    spread = max(r["sec_per_1k_max"] / r["sec_per_1k_min"] for r in rows.values())
    assert f"a case's rounds span up to {spread:.1f}× here" in prose
    before = [
        json.loads((ROOT / "benchmarks" / f"results_sb3_hopper_cpu_bound_{i}.json").read_text())["rows"]
        for i in (1, 2)
    ]
    earlier = " and ".join(
        f"{next(r for r in run if r['case'] == 'td3')['ratio_to_sb3']:.2f}" for run in before
    )
    assert f"the two runs before the actor-step lever read TD3 / SB3 {earlier}" in prose
    assert (
        f"AR-TD3 1:1 {cost['ar_td3_1']:.2f} and EAR-TD3 {cost['ear_td3']:.2f} s / 1k steps "
        f"({cost['ar_td3_1'] / td3_sb3:.2f}× and {cost['ear_td3'] / td3_sb3:.2f}× SB3's TD3)" in prose
    )
    assert (
        f"EAR-DDPG / AR-DDPG 1:1 is {cost['ear'] / ar1:.2f} and EAR-TD3 / AR-TD3 1:1 "
        f"{cost['ear_td3'] / cost['ar_td3_1']:.2f}" in prose
    )
    sac = ", ".join(f"{cost[c] / cost['td3']:.2f}×" for c in ("sac", "ar_sac_1")) + " and "
    assert (
        f"SAC {cost['sac']:.2f}, AR-SAC 1:1 {cost['ar_sac_1']:.2f} and EAR-SAC {cost['ear_sac']:.2f} s / 1k "
        f"steps ({sac}{cost['ear_sac'] / cost['td3']:.2f}× the project's TD3)" in prose
    )


def test_learning_readmes_seed_2_curves_are_the_metrics():
    """The learning README's words on the seed-2 runs' gaits at named 20k marks, from their metrics.csv."""
    learning = ROOT / "docs" / "results" / "learning"
    prose = " ".join((learning / "README.md").read_text().split())

    def gaits(setting: str) -> dict[int, tuple[str, float, float]]:
        rows = [ln.split(",") for ln in (learning / "record_main" / setting / "seed-2" / "metrics.csv")
                .read_text().splitlines()[1:]]  # fmt: skip
        ret = {int(f): float(v) for f, k, v in rows if k == "eval/return"}
        length = {int(f): float(v) for f, k, v in rows if k == "eval/episode_length"}
        out = {}
        for f in ret:
            per = ret[f] / length[f]
            out[f] = ("hops" if length[f] > 500 and per > 2 else "stands" if length[f] > 500 else "falls",
                      length[f], per)  # fmt: skip
        return out

    ear, ar = gaits("ear_ddpg"), gaits("ar_ddpg_1")
    assert [ear[f][0] for f in (140_000, 160_000)] == ["stands", "stands"]
    assert all(g == "falls" for f, (g, _, _) in ear.items() if f > 160_000)
    assert (
        f"({ear[140_000][1]:.0f} and {ear[160_000][1]:.0f} steps at {ear[140_000][2]:.2f} and "
        f"{ear[160_000][2]:.2f} a step)" in prose
    )
    assert [ar[f][0] for f in (100_000, 140_000, 260_000, 280_000, 300_000)] == [
        "stands", "stands", "hops", "falls", "hops"
    ]  # fmt: skip
    assert "its seed 2 stood at 100k and 140k, hopped at 260k, fell at 280k and hops at 300k" in prose


def test_readmes_algorithm_table_is_the_registry():
    """The README's algorithm table lists every conf/algo file (but the sweep alias), and each row's learner,
    adversary kind and loss classes are the registered algorithm object's (losses subclass the named base)."""
    import torchrl.objectives

    import torchrl_robust
    from torchrl_robust.algorithms import ALGORITHMS

    text = (ROOT / "README.md").read_text()
    table = text.split("<!-- algorithm table -->\n", 1)[1].split("\n\n", 1)[0].splitlines()[2:]
    rows = {}
    for line in table:
        key, learner, adversary, losses = (c.strip() for c in line.strip("|").split("|"))
        rows[key.strip("`")] = (learner, adversary, re.findall(r"`(\w+)`", losses))
    files = {p.stem for p in (ROOT / "conf" / "algo").glob("*.yaml")} - {"ar_ddpg_10"}
    assert set(rows) == files == set(ALGORITHMS)
    for key, (learner, adversary, losses) in rows.items():
        algorithm = ALGORITHMS[key]
        assert algorithm.display_name.endswith(learner), key
        kind = "network" if algorithm.learned_adversary else ("vertex" if key.startswith("ear_") else "none")
        assert {"network": "adversary network", "vertex": "vertex", "none": "none (α = 0)"}[kind] in adversary
        protagonist, *rest = losses
        base = rest.pop() if rest and hasattr(torchrl.objectives, rest[-1]) else None
        assert issubclass(getattr(torchrl_robust, protagonist), getattr(torchrl.objectives, f"{learner}Loss"))
        assert base in (None, f"{learner}Loss"), key
        assert [name.startswith("AR") for name in rest] == ([True] if kind == "network" else []), key
        assert all(name in torchrl_robust.__all__ for name in [protagonist, *rest]), key


def _listed(values: list[str]) -> str:
    return values[0] if len(values) == 1 else ", ".join(values[:-1]) + " and " + values[-1]


def ddpg_parity_sentence() -> str:
    """The README's DDPG side-by-side sentence, from benchmarks/reference_parity/results.json."""
    data = json.loads((ROOT / "benchmarks" / "reference_parity" / "results.json").read_text())
    runs = {impl: sorted((r for r in data["runs"] if (r["impl"], r["algo"]) == (impl, "ddpg")),
                         key=lambda r: r["seed"]) for impl in ("project", "sb3")}  # fmt: skip
    n = len(runs["project"])
    assert (
        n == len(runs["sb3"]) and n >= 1 and all(r["frames"] == 300_000 for rs in runs.values() for r in rs)
    )

    def hops(c):  # the studies' rule, on one evaluation's mean episode
        return c["episode_length"] > 500 and c["return"] / c["episode_length"] > 2

    row = next(r for r in data["summary"]["table"] if (r["algo"], r["frames"]) == ("ddpg", 300_000))
    ends = {impl: _listed([f"{r['curve'][-1]['return']:,.0f}" for r in rs]) for impl, rs in runs.items()}
    final = {impl: sum(hops(r["curve"][-1]) for r in rs) for impl, rs in runs.items()}
    ever = {impl: sum(hops(c) for r in rs for c in r["curve"]) for impl, rs in runs.items()}
    marks = {impl: sum(len(r["curve"]) for r in rs) for impl, rs in runs.items()}
    seeds = f"{n} seed{'s' if n > 1 else ''} a side" + (" so far" if n < 3 else "")  # the issue asks for 3
    return (
        f"The DDPG pair, {seeds}: at 300k the project's runs end at {ends['project']} and SB3's at "
        f"{ends['sb3']} ({final['project']} and {final['sb3']} of them hop; median Q/MC "
        f"{row['project']['q_bias_ratio_median']:.2f} and {row['sb3']['q_bias_ratio_median']:.2f}), and "
        f"{ever['project']} of the project's {marks['project']} evaluations hop against {ever['sb3']} of "
        f"SB3's {marks['sb3']}."
    )


def test_readmes_ddpg_parity_sentence_is_the_record():
    text = " ".join((ROOT / "README.md").read_text().split())
    assert ddpg_parity_sentence() in text
    # the same settings and seed in two benchmarks give the same return: the ladder's last rung
    runs = json.loads((ROOT / "benchmarks" / "reference_parity" / "results.json").read_text())["runs"]
    ours = next(r for r in runs if (r["impl"], r["algo"], r["seed"]) == ("project", "ddpg", 0))
    at_200k = next(c["return"] for c in ours["curve"] if c["frames"] == 200_000)
    ladder = json.loads((ROOT / "benchmarks" / "learning_ladder" / "results.json").read_text())["rungs"]
    rung = next(r for r in ladder if r["rung"] == "random_frames")  # the last: the field's settings
    # "diverged further in both seeds at the main job's 256-256 size ... no DDPG of the ladder hopped"
    first, size = (next(r for r in ladder if r["rung"] == name) for name in ("defaults_v2", "size_256"))
    assert len(size["seeds"]) == 2 and min(size["q_bias_ratios"]) > max(first["q_bias_ratios"])
    assert min(size["q_bias_ratio_last5_median"]) > max(first["q_bias_ratio_last5_median"])
    assert all(r["hops"] == 0 and r["frames"] == 200_000 for r in ladder)
    assert "diverged further in both seeds at the main job's 256-256 size" in text
    assert rung["seeds"][0] == 0 and round(rung["returns"][0]) == round(at_200k)
    assert f"seed-0 DDPG return at 200k, {at_200k:,.0f}, is the learning ladder's last rung's" in text
