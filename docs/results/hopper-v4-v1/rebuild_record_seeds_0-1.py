"""Rebuilds the record of the study's seeds 0 and 1 from the interim report published at a8f1ba6.

Run once (from the repository root): ``python docs/results/hopper-v4-v1/rebuild_record_seeds_0-1.py``.

Seeds 0 and 1 of all four algorithms were trained and evaluated in earlier sessions, whose
``outputs/`` did not survive the machine: their checkpoints, per-episode returns and
learning curves are gone. What survives is the interim report committed at a8f1ba6:
every run × cell mean (``summary_*.csv``), each run's final evaluation, frames and speed
(``summary_training.csv``, the runs table of ``results.md``) and each run's scores
(``results.json``). This script writes those into the record's layout, marking every
file it writes as rebuilt, and checks that the scores recomputed from the rebuilt cells
equal the published ones. What it cannot rebuild it leaves out: episodes' returns (the
report then pairs on cells), metrics (no learning curves), checkpoints (no re-evaluation),
training wall time (``train_time_s`` is null).
"""

import csv
import io
import json
import math
import re
import subprocess
from pathlib import Path

from torchrl_robust.evaluation.report import load_episodes, run_scores

SOURCE = "a8f1ba6"
STUDY = "docs/results/hopper-v4-v1"
RECORD = Path(STUDY) / "record"
ALGOS = {"ddpg": (None, None), "ear_ddpg": (None, None), "ar_ddpg": (1, "extra"), "ar_ddpg_10": (10, "extra")}
PROVENANCE = (
    f"rebuilt from {STUDY} at commit {SOURCE} by rebuild_record_seeds_0-1.py; the run's outputs were lost, "
    "so its episodes' returns, metrics and checkpoints are not in the record"
)


def _show(name: str) -> str:
    return subprocess.run(
        ["git", "show", f"{SOURCE}:{STUDY}/{name}"], check=True, capture_output=True, text=True
    ).stdout


def _csv(name: str) -> list[dict]:
    return [r for r in csv.DictReader(io.StringIO(_show(name))) if r["status"] == "ok"]


def _num(text: str) -> float | None:
    return float(text) if text else None


def _runs_table() -> dict[tuple[str, int], dict]:
    """label, seed → frames, s / 1k steps, under vertex attack (from results.md's Runs table)."""
    md = _show("results.md")
    table = md.split("## Runs\n", 1)[1].split("\n## ", 1)[0]
    out = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and re.fullmatch(r"\d+", cells[1]):
            out[(cells[0], int(cells[1]))] = {
                "frames": int(cells[2].replace(",", "")),
                "sec_per_1k_steps": float(cells[3]),
                "final_eval_return_vertex_adversary": float(cells[5]),
            }
    return out


def main() -> None:
    """Writes the record of the 8 runs and checks their scores against the published ones."""
    runs_md = _runs_table()
    training = _csv("summary_training.csv")
    cells = {"mass_friction": _csv("summary_mass_friction.csv"),
             "action_perturbation": _csv("summary_action_perturbation.csv")}  # fmt: skip
    for t in training:
        job, algo, seed = t["job"], t["job"].split("__")[0].removeprefix("algo-"), int(t["seed"])
        ratio, schedule = ALGOS[algo]
        info = {"algo": t["algo"], "env": t["env"], "alpha": float(t["alpha"]), "seed": seed,
                "update_ratio": ratio, "schedule": schedule}  # fmt: skip
        table = runs_md[(t["label"], seed)]
        train = RECORD / "train" / job
        (train / ".hydra").mkdir(parents=True, exist_ok=True)
        overrides = [f"seed={seed}", f"algo={algo}", "+sweep=hopper_study", "logger=csv"]
        (train / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
        result = {
            "status": "complete",
            **info,
            "frames": table["frames"],
            "total_frames": 300_000,
            "final_eval_return": float(t["return_mean"]),
            "final_eval_return_std": _num(t["return_std"]),
            "eval_episodes": int(t["episodes"]),
            "final_eval_return_vertex_adversary": table["final_eval_return_vertex_adversary"],
            "sec_per_1k_steps": table["sec_per_1k_steps"],
            "train_time_s": None,
            "record": PROVENANCE,
        }
        (train / "result.json").write_text(json.dumps(result, indent=1))
        for sweep, rows in cells.items():
            mine = [r for r in rows if r["job"] == job]
            grid = [{"mass": float(r["mass"]), "friction": float(r["friction"]), "kind": r["perturbation"],
                     "level": float(r["level"]), "return_mean": float(r["return_mean"]),
                     "return_std": _num(r["return_std"]), "ci_low": _num(r["ci_low"]),
                     "ci_high": _num(r["ci_high"]), "episodes": int(r["episodes"])}
                    for r in mine]  # fmt: skip
            run = {**info, "run_dir": mine[0]["run_dir"], "frames": table["frames"]}
            payload = {"record": PROVENANCE, "runs": [{"run": run, "rows": grid}]}
            dest = RECORD / sweep / job
            (dest / ".hydra").mkdir(parents=True, exist_ok=True)
            (dest / ".hydra" / "overrides.yaml").write_text(f"- checkpoint={mine[0]['run_dir']}\n")
            (dest / "grid.json").write_text(json.dumps(payload, indent=1))
    # the rebuilt cells must give the published scores
    published = json.loads(_show("results.json"))["scores"]
    grid, actions = load_episodes(RECORD / "mass_friction"), load_episodes(RECORD / "action_perturbation")
    scores = run_scores(grid, actions)
    rebuilt = {key: s for key, s in scores.items() if f"{key[0]}|seed={key[1]}" in published}
    assert len(rebuilt) == len(published) == 8, (len(rebuilt), len(published))  # later runs may be beside
    for (label, seed), s in rebuilt.items():
        for metric, value in s.items():
            expected = published[f"{label}|seed={seed}"][metric]
            assert math.isclose(value, expected, rel_tol=1e-9), (label, seed, metric, value, expected)
    print(f"rebuilt {len(training)} runs under {RECORD}; their scores equal {SOURCE}'s results.json")


if __name__ == "__main__":
    main()
