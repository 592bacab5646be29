"""The notebooks: committed without outputs, with a fast mode, and executed end to end (fast mode).

Execution goes through nbmake in a subprocess (each notebook runs from its own folder, as in
Jupyter); it needs the ``notebooks`` extra and is skipped without it.
"""

import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
HAS_NBMAKE = all(importlib.util.find_spec(m) for m in ("nbmake", "ipykernel"))


def test_there_are_notebooks():
    assert [p.name for p in NOTEBOOKS] == [
        "01_components_in_your_pipeline.ipynb",
        "02_robustness_report.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path):
    nb = json.loads(path.read_text())
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None, f"cell {i} has outputs"
    source = "".join("".join(c["source"]) for c in nb["cells"])
    assert 'os.environ.get("TORCHRL_ROBUST_FAST", "1") == "1"' in source


@pytest.mark.slow
@pytest.mark.skipif(not HAS_NBMAKE, reason='needs the notebooks extra: pip install -e ".[notebooks]"')
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_in_fast_mode(path, tmp_path):
    env = {
        **os.environ,
        "TORCHRL_ROBUST_FAST": "1",
        "TORCHRL_ROBUST_NOTEBOOK_OUT": str(tmp_path),  # fresh runs, not those of an earlier session
        "WANDB_MODE": "disabled",
    }
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--nbmake", str(path)]
    started = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    elapsed = time.perf_counter() - started
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    print(f"{path.name}: {elapsed:.1f} s")
