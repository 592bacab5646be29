"""The documentation site: it builds offline with warnings as errors, and what it says is checked.

One Sphinx build (``sphinx-build -W``, as a reader or CI would run it) serves the module; the pages'
commands compose, their Python blocks run, and their numbers are the generated ones. Moved here from
``tests/test_readme.py`` with the README sections they check.
"""

import dataclasses
import json
import math
import os
import re
import shlex
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import main_job_time

from torchrl_robust.config import ALGO_CONFIGS, Config, run_dir_name
from torchrl_robust.evaluation.cost import same_vm_cost

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _page(name: str) -> str:
    return (DOCS / name).read_text()


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site, built as the README says: offline, every warning an error."""
    out = tmp_path_factory.mktemp("site")
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(out)]
    started = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    print(f"sphinx-build: {time.perf_counter() - started:.1f} s")
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-8000:]
    return out


def _text(html: Path) -> str:
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html.read_text()))


def test_the_site_has_its_pages(site):
    for page in ("index", "getting-started", "guide/commands", "config", "design", "studies",
                 "tutorials/pipeline", "tutorials/01_components_in_your_pipeline",
                 "tutorials/02_robustness_report", "api/components", "results/hopper-v4/README"):  # fmt: skip
        assert (site / f"{page}.html").exists(), page
    import torchrl_robust
    from torchrl_robust.algorithms import make_algorithm, register_algorithm
    from torchrl_robust.evaluation import evaluate_grid, write_report
    from torchrl_robust.trainers import load_run, train, train_seeds

    pages = {
        "components": [getattr(torchrl_robust, n) for n in ("ActionMixTransform", "VertexAdversaryModule",
                       "LossCritic", "AlphaSchedule", "RobustDDPGLoss", "RobustTD3Loss",
                       "ARDDPGAdversaryLoss")],
        "algorithms": [make_algorithm, register_algorithm],
        "trainers": [train, train_seeds, load_run],
        "evaluation": [evaluate_grid, write_report],
    }  # fmt: skip
    for page, objects in pages.items():
        html = (site / "api" / f"{page}.html").read_text()
        for obj in objects:
            assert f'id="{obj.__module__}.{obj.__qualname__}"' in html, (page, obj)
    # the notebooks are rendered (their code, not executed: stored without outputs)
    assert "ActionMixTransform" in _text(site / "tutorials" / "01_components_in_your_pipeline.html")


def test_the_config_reference_lists_every_key_of_the_schema(site):
    """Generated from config.py: every key of every group and algorithm, with its run.py default."""
    page = _text(site / "config.html")
    defaults = Config()
    groups = [
        f.name for f in dataclasses.fields(Config) if dataclasses.is_dataclass(getattr(defaults, f.name))
    ]
    assert {"env", "grid", "network", "optim", "exploration", "train", "logger"} <= set(groups)
    for prefix in groups:
        if prefix == "algo":
            continue
        for field in dataclasses.fields(getattr(defaults, prefix)):
            assert f"{prefix}.{field.name}" in page, f"{prefix}.{field.name}"
    for schema in ALGO_CONFIGS.values():
        for field in dataclasses.fields(schema):
            assert f"algo.{field.name}" in page
    for key in ("alpha", "seeds", "compile", "checkpoint"):
        assert f" {key} " in page
    # run.py's default where conf/ differs from the schema (the field's settings), "same" where it does not
    row = re.search(r"env\.reward_scale float (\S+) (\S+)", page)
    assert row and row.groups() == ("0.01", "1.0"), row and row.groups()
    row = re.search(r"network\.critic_layer_norm bool (\S+) (\S+)", page)
    assert row and row.groups() == ("false", "same"), row and row.groups()
    assert "+preset=tessler" in page and "env=Hopper-v4" in page  # the config groups


def test_a_missing_meaning_docstring_or_reference_fails_the_build(tmp_path):
    """The checks are real: a key without an Attributes: entry, a public name without a docstring, a
    reference to nothing."""
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import trr_docs
    finally:
        sys.path.remove(str(DOCS / "_ext"))

    @dataclasses.dataclass
    class Partly:
        """A schema.

        Attributes:
            documented: it has a meaning.
        """

        documented: int = 1
        undocumented: int = 2

    with pytest.raises(ValueError, match="no meaning for undocumented"):
        trr_docs.config_rows(Partly, Partly(), "x.", "group x")
    # a tiny site whose module has a public function without a docstring and a broken reference
    probe = '"""A probe: see :func:`no_such_function`."""\n\n__all__ = ["f"]\n\n\ndef f():\n    pass\n'
    (tmp_path / "torchrl_robust_probe.py").write_text(probe)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "conf.py").write_text(
        textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(tmp_path)!r}, {str(DOCS / "_ext")!r}]
        extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "trr_docs"]
        trr_api_packages = ["torchrl_robust_probe"]
        nitpicky = True
        """)
    )
    index = "Probe\n=====\n\n.. automodule:: torchrl_robust_probe\n   :members:\n"
    (tmp_path / "src" / "index.rst").write_text(index)
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(tmp_path / "src"),
           str(tmp_path / "o")]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0, "a public function without a docstring, and a broken reference, built"
    assert "torchrl_robust_probe.f has no docstring" in proc.stderr, proc.stderr[-3000:]
    assert "reference target not found: no_such_function" in proc.stderr, proc.stderr[-3000:]


def test_getting_started_includes_the_readmes_set_up_commands():
    """One source: the page includes the README's block; the run folder it names is run.py's."""
    readme = (ROOT / "README.md").read_text()
    start, end = "<!-- docs: set-up commands -->", "<!-- docs: end of set-up commands -->"
    block = readme.split(start)[1].split(end)[0]
    assert "python run.py algo=ear_ddpg env=Hopper-v4 alpha=0.1" in block
    page = _page("getting-started.md")
    assert start in page and end in page
    # Hydra's override_dirname sorts the command's overrides and joins them with the config's separators
    overrides = "__".join(sorted(["algo=ear_ddpg", "env=Hopper-v4", "alpha=0.1"])).replace("=", "-")
    assert f"`{run_dir_name(None, 'Hopper-v4', 'ear_ddpg', overrides)}/`" in page


def test_getting_starteds_time_is_the_benchmarks():
    """The main job's time on the page is the EAR-DDPG benchmark's rate over its learning frames."""
    rate, hours = main_job_time()
    text = " ".join(_page("getting-started.md").split())
    assert f"{rate:.1f} s per 1,000 learning frames" in text
    assert f"About {round(hours)} h" in text


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_the_pipeline_pages_python_blocks_run(tmp_path, monkeypatch):
    """The tutorial's blocks run top to bottom in one namespace, as a reader would paste them."""
    monkeypatch.chdir(tmp_path)
    blocks = _python_blocks(_page("tutorials/pipeline.md"))
    assert len(blocks) >= 6
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "docs/tutorials/pipeline.md", "exec"), namespace)
    assert namespace["ar_td3_adversary"].alpha_schedule is namespace["alpha"]


def _table_commands(prefix: str) -> list[str]:
    return [c for c in re.findall(r"`([^`]+)`", _page("guide/commands.md")) if c.startswith(prefix)]


def test_every_run_py_command_of_the_commands_page_composes(tmp_path):
    """Each `python run.py ...` of the command tables composes (launchers, presets) and validates."""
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
    """The commands page's benchmark scripts, with tiny budgets."""
    assert len(_table_commands("python benchmarks/")) == 3
    env = {**os.environ, "WANDB_MODE": "disabled"}
    out = tmp_path / "speed.json"
    cases = "ddpg,ar_1_extra,ear,floor,sb3_ddpg"  # sb3_ddpg: Stable-Baselines3's DDPG (the reference extra)
    cmd = [sys.executable, "benchmarks/train_speed.py", "--env", "Pendulum-v1", "--frames-per-round", "50",
           "--rounds", "1", "--warmup", "300", "--cases", cases, "--out", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["case"]: r for r in json.loads(out.read_text())["rows"]}
    assert set(rows) == {*cases.split(",")} and rows["ar_1_extra"]["ratio_to_ar_1_extra"] == 1
    # the DDPG family beside SB3's DDPG, timed in the same rounds
    sb3 = rows["sb3_ddpg"]["sec_per_1k_median"]
    assert (
        rows["ddpg"]["ratio_to_sb3"] == rows["ddpg"]["sec_per_1k_median"] / sb3
        and rows["ear"]["ratio_to_sb3"]
    )
    assert rows["floor"]["ratio_to_sb3"] is None and 0 < rows["sb3_ddpg"]["update_share"] < 1
    # each case names its algorithm as the report does, so a study report can pair it with its runs
    assert [rows[c]["label"] for c in ("ddpg", "ar_1_extra", "ear", "floor", "sb3_ddpg")] == [
        "DDPG", "AR-DDPG (1:1)", "EAR-DDPG", None, "Stable-Baselines3 DDPG"]  # fmt: skip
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


def test_profile_update_splits_a_step_into_parts_that_add_up(tmp_path):
    """benchmarks/profile_update.py's timers, in process: the parts of a step add up to the step, and a
    case's overrides reach its trainer (here the twins in one vmap call)."""
    import argparse

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from profile_update import PARTS, ProjectUpdates, SB3Updates
    finally:
        sys.path.pop(0)
    args = argparse.Namespace(env="Pendulum-v1", device="cpu", threads=1, warmup=300, override=[])
    project = ProjectUpdates("td3", args, tmp_path / "td3", ["algo.vmap_critics=true"])
    sb3 = SB3Updates("sb3_td3", args)
    try:
        assert project.trainer.loss.deactivate_vmap is False
        before = project.trainer.state.updates
        for case in (project, sb3):
            total, parts = case.run(6)
            assert set(parts) <= set(PARTS) and parts["backward"] > 0 and parts["adam_critic"] > 0
            assert parts["other"] >= 0 and math.isclose(sum(parts.values()), total, rel_tol=1e-9)
        assert project.trainer.state.updates == before + 6
        assert project.times["loss_actor"] > 0 and project.times["target"] > 0  # the delayed steps ran
    finally:
        project.close()
        sb3.close()


@pytest.mark.parametrize("lever", ["bound", "actor_q2"])
def test_lever_ab_times_both_variants_and_restores_the_code(tmp_path, monkeypatch, lever):
    """benchmarks/lever_ab.py in process, tiny: a row per case with both variants timed, and the code as it
    is after it (the losses' bound copies back in place, the TD3 loss's actor step on Q1 only): the
    variant without the lever is a patch, not a change to the code."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import lever_ab
    finally:
        sys.path.pop(0)
    from torchrl_robust.objectives import bound, robust_td3
    from torchrl_robust.trainers.trainer import Trainer

    built = []
    monkeypatch.setattr(lever_ab, "Trainer", lambda *a, **k: built.append(Trainer(*a, **k)) or built[-1])
    out = tmp_path / "ab.json"
    monkeypatch.setattr(sys, "argv", ["lever_ab.py", "--lever", lever, "--cases", "td3", "--blocks", "2",
                                      "--updates", "2", "--out", str(out)])  # fmt: skip
    lever_ab.main()
    with_, without, _ = lever_ab.LEVERS[lever]
    payload = json.loads(out.read_text())
    (row,) = payload["rows"]
    assert payload["meta"]["lever"] == lever
    assert row["case"] == "td3" and len(row[f"{with_}_ms_blocks"]) == len(row[f"{without}_ms_blocks"]) == 2
    assert row["ratio"] > 0 and row["ratio_range"][0] <= row["ratio"] <= row["ratio_range"][1]
    assert (
        robust_td3.bound_copies is bound.bound_copies
        and robust_td3.bound_or_swapped is bound.bound_or_swapped
    )
    assert built and built[0].loss.actor_values_of_all_critics is False


def test_the_design_pages_layers_are_the_layer_tests(site):
    """The design page's layer list is read from tests/test_layers.py, the list that test enforces."""
    from test_layers import LAYERS

    text = _text(site / "design.html")
    positions = [text.index(f"torchrl_robust.{group[0]}") for group in LAYERS]
    assert positions == sorted(positions)


def test_the_results_pages_cost_table_is_the_benchmarks():
    """The training-cost table on the results page is benchmarks/results_hopper_cpu.json's, cell for cell."""
    rows = {
        r["case"]: r
        for r in json.loads((ROOT / "benchmarks" / "results_hopper_cpu.json").read_text())["rows"]
    }
    cases = ["ddpg", "ar_10_extra", "ar_1_extra", "ar_1_alternate", "ear", "ear_sign", "floor"]
    seconds = " | ".join(f"{rows[c]['sec_per_1k_median']:.2f}" for c in cases)
    ratios = " | ".join(f"{rows[c]['ratio_to_ar_1_extra']:.2f}" for c in cases)
    page = _page("studies.md").splitlines()
    assert f"| s / 1k steps | {seconds} |" in page
    assert f"| / AR-DDPG 1:1 | {ratios} |" in page


def test_the_third_editions_design_tables_are_its_scripts_output():
    """docs/results/hopper-v4-v3/DESIGN.md: the power and budget tables are design_numbers.py's output from
    the committed records, and the prose numbers that quote them or the records agree."""
    sys.path.insert(0, str(ROOT / "docs" / "results" / "hopper-v4-v3"))
    try:
        import design_numbers
    finally:
        sys.path.pop(0)
    text = (ROOT / "docs" / "results" / "hopper-v4-v3" / "DESIGN.md").read_text()
    for name, table in design_numbers.rendered().items():
        assert f"<!-- {name} table -->\n{table}\n<!-- end of {name} table -->" in text, name
    prose = " ".join(text.split())
    total = design_numbers.budget_table()[-3]
    full, reduced = (float(x) for x in re.findall(r"\*\*\d+\*\* \((\d+) h of two cores\)", total)[:2])
    quoted = f"the reduced plan needs about {reduced:.0f} (the budget table's totals), and the full one about"
    assert f"{quoted} {full:.0f}" in prose
    assert any(" | **no** | " in row for row in design_numbers.budget_table()), (
        "the prose names overrunning rows"
    )
    # the rows whose TOST margin at 8 vs 8 is inside the ±300 margin fixed in advance: the one named
    inside = [
        r.split(" | ")[:2] for r in design_numbers.power_table()[2:] if float(r.split(" | ")[5][1:]) <= 300
    ]
    assert inside == [["| EAR-TD3 − AR-TD3 (1:1)", "worst cell"]]
    assert (
        "margin ±300 return" in prose
        and "only EAR-TD3 − AR-TD3(1:1)'s worst cell, SD 85, is inside it" in prose
    )
    bench = {
        r["case"]: r["sec_per_1k_median"] for r in json.loads(design_numbers.BENCHMARK.read_text())["rows"]
    }
    assert f"EAR-DDPG / AR-DDPG(1:1) = {bench['ear'] / bench['ar_1_extra']:.2f}" in prose
    runs = json.loads(design_numbers.MAIN_JOB.read_text())["runs"]
    hopping = sorted(r["return"] for r in runs if r["seed"] in (0, 1) and r["hops"])
    assert f"returned {hopping[0]:,.0f}–{hopping[-1]:,.0f}" in prose
    assert design_numbers.FAMILY == 6 and "Holm over all six" in prose
