"""Learners or settings? The project's TD3 and DDPG beside Stable-Baselines3's, at the field's settings.

    # one job per implementation x algorithm x seed, each in its own process with one torch thread;
    # a job writes <out>/<impl>-<algo>-seed<s>.json when it finishes (jobs whose JSON is there are
    # skipped, so pointing --out at the committed record trains only what it lacks); the project's
    # run folders (checkpoints, buffers) go to --workdir, outside the checkout
    python benchmarks/reference_parity.py train --impl project sb3 --algo td3 --seeds 0 1 2 \
        --frames 300000 --jobs 2 --out benchmarks/reference_parity/runs --workdir /tmp/reference-parity
    # curves with 95% CI bands, the table at 100k / 200k / 300k with Welch's t test, the JSON
    python benchmarks/reference_parity.py report benchmarks/reference_parity/runs \
        --out benchmarks/reference_parity

Both sides get the settings of CleanRL's ``td3_continuous_action.py`` / ``ddpg_continuous_action.py``
and the TD3 paper (``SETTINGS`` below): Hopper-v4, 256-256 ReLU actor and critic, a plain critic (no
LayerNorm), Adam 3e-4 for both, batch 256, γ 0.99, τ 0.005, a 1M buffer, 25k uniform-random frames,
Gaussian exploration σ 0.1, unscaled rewards, one gradient step per env step; TD3 adds twin critics,
target noise 0.2 clipped at 0.5 and a policy delay of 2 (targets soft-updated on the actor's steps).
Truncation bootstraps and termination does not, on both sides.

The one difference left on purpose: the project collects 50 frames, then takes 50 gradient steps
(``train.frames_per_batch=50``, its collector's phase), SB3 takes one after every frame (``train_freq=1``).
Both take one gradient step per env step; SpinningUp's TD3 uses the same 50-frame phases.

Evaluation is the same on both sides: every 10k frames, 10 deterministic episodes (no exploration
noise) whose env seeds are fixed: episode ``e`` of run seed ``s`` is reset with seed ``s + 1_000_003 + e``
and then reset once more, which is what the project's ``env.set_seed`` + ``rollout`` does (its
initial states are therefore identical, checked by ``--check-eval``). The critic's calibration
(``Q(s, π(s))`` of the first critic against the discounted return those states earned,
``torchrl_robust.trainers.evaluation.critic_calibration``) is computed on the same episodes.

This is a benchmark, not a test: it trains for hours, prints numbers and writes JSON / PNG / Markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")

import gymnasium as gym
import numpy as np
import torch
from job_pool import die_with_parent
from scipy import stats

from torchrl_robust.evaluation.analysis import gait_of
from torchrl_robust.trainers.evaluation import Episode, critic_calibration

ENV = "Hopper-v4"
EVAL_SEED_OFFSET = 1_000_003  # torchrl_robust.trainers.trainer.eval_seeds
SETTINGS = {
    "cells": [256, 256],
    "lr": 3e-4,
    "batch_size": 256,
    "gamma": 0.99,
    "tau": 0.005,
    "buffer_size": 1_000_000,
    "random_frames": 25_000,
    "sigma": 0.1,
    "policy_noise": 0.2,
    "noise_clip": 0.5,
    "policy_delay": 2,
    "eval_every": 10_000,
    "eval_episodes": 10,
}
MARKS = (100_000, 200_000, 300_000)


def project_overrides(algo: str, seed: int, frames: int) -> list[str]:
    """The ``run.py`` overrides that put the project's trainer at ``SETTINGS``."""
    s, cells = SETTINGS, "[" + ",".join(map(str, SETTINGS["cells"])) + "]"
    return [
        f"algo={algo}", f"seed={seed}", f"env={ENV}", "logger=csv", "threads=1",
        f"network.actor_cells={cells}", f"network.critic_cells={cells}",
        "network.actor_activation=relu", "network.critic_activation=relu", "network.critic_layer_norm=false",
        f"optim.actor_lr={s['lr']}", f"optim.critic_lr={s['lr']}", f"optim.batch_size={s['batch_size']}",
        f"optim.gamma={s['gamma']}", f"optim.tau={s['tau']}", f"optim.buffer_size={s['buffer_size']}",
        "env.reward_scale=1.0", "exploration.noise=gaussian", f"exploration.sigma={s['sigma']}",
        f"train.total_frames={frames}", f"train.init_random_frames={s['random_frames']}",
        f"train.eval_every={s['eval_every']}", f"train.eval_episodes={s['eval_episodes']}",
        "train.eval_adversary=false", "train.utd_ratio=1.0",
    ] + (
        [f"algo.policy_delay={s['policy_delay']}", f"algo.policy_noise={s['policy_noise']}",
         f"algo.noise_clip={s['noise_clip']}"]
        if algo == "td3" else []
    )  # fmt: skip


def eval_seeds(seed: int) -> list[int]:
    """The env seeds of one evaluation of run ``seed`` (the project's, for both sides)."""
    return [seed + EVAL_SEED_OFFSET + e for e in range(SETTINGS["eval_episodes"])]


def _initial_obs(env: gym.Env, seed: int) -> np.ndarray:
    # TorchRL's GymEnv.set_seed resets with the seed; its rollout then resets once more
    env.reset(seed=seed)
    return env.reset()[0]


@torch.no_grad()
def evaluate_policy(policy, critic, seed: int, env: gym.Env) -> dict:
    """Deterministic episodes on the fixed seeds; returns, lengths, hops and the critic's calibration."""
    episodes = []
    for s in eval_seeds(seed):
        obs = _initial_obs(env, s)
        states, actions, rewards, term = [], [], [], False
        while True:
            o = torch.as_tensor(obs, dtype=torch.float32)
            a = policy(o)
            obs, r, term, trunc, _ = env.step(a.numpy())
            states.append(o), actions.append(a), rewards.append(r)
            if term or trunc:
                break
        q = critic(torch.stack(states), torch.stack(actions)).reshape(-1).double().numpy()
        episodes.append(Episode(float(np.sum(rewards)), len(rewards), bool(term), np.asarray(rewards), q))
    return _eval_row(episodes)


def _eval_row(episodes: list[Episode]) -> dict:
    returns = [e.ret for e in episodes]
    lengths = [e.length for e in episodes]
    calibration = critic_calibration(episodes, gamma=SETTINGS["gamma"], reward_scale=1.0)
    return {
        "return": float(np.mean(returns)),
        "episode_length": float(np.mean(lengths)),
        "returns": returns,
        "lengths": lengths,
        "q_bias_ratio": calibration["q_bias_ratio"],
        "q_mean": calibration["q_mean"],
        "mc_return": calibration["mc_return"],
    }


def gait(row: dict) -> str:
    """``hops`` / ``stands`` / ``falls`` of one evaluation (the study's rule, :func:`gait_of`)."""
    length = row["episode_length"]
    return gait_of({"episode_length": length, "return_per_step": row["return"] / max(length, 1)})


# ---------------------------------------------------------------------------------------------- SB3


def make_sb3(algo: str, env: gym.Env, seed: int, learning_starts: int = SETTINGS["random_frames"]):
    """Stable-Baselines3's ``TD3`` / ``DDPG`` on ``env`` at ``SETTINGS`` (also train_speed.py's SB3 cases)."""
    from stable_baselines3 import DDPG, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    s, n = SETTINGS, env.action_space.shape[0]
    kwargs = {
        "learning_rate": s["lr"], "buffer_size": s["buffer_size"], "learning_starts": learning_starts,
        "batch_size": s["batch_size"], "tau": s["tau"], "gamma": s["gamma"], "train_freq": 1,
        "gradient_steps": 1, "action_noise": NormalActionNoise(np.zeros(n), s["sigma"] * np.ones(n)),
        "policy_kwargs": {"net_arch": list(s["cells"])}, "seed": seed, "device": "cpu", "verbose": 0,
    }  # fmt: skip
    if algo == "td3":
        return TD3(
            "MlpPolicy", env, policy_delay=s["policy_delay"], target_policy_noise=s["policy_noise"],
            target_noise_clip=s["noise_clip"], **kwargs,
        )  # fmt: skip
    if algo == "ddpg":
        return DDPG("MlpPolicy", env, **kwargs)
    raise ValueError(f"algo {algo!r}: Stable-Baselines3's side is td3 or ddpg.")


def train_sb3(algo: str, seed: int, frames: int) -> dict:
    """Stable-Baselines3's TD3 / DDPG at ``SETTINGS``, evaluated every ``eval_every`` frames."""
    from stable_baselines3.common.callbacks import BaseCallback

    s = SETTINGS
    env, eval_env = gym.make(ENV), gym.make(ENV)
    model = make_sb3(algo, env, seed)
    curve: list[dict] = []
    started = time.perf_counter()
    eval_time = [0.0]

    def policy(o):
        return torch.as_tensor(model.predict(o.numpy(), deterministic=True)[0], dtype=torch.float32)

    def critic(obs, act):
        # SB3's critic takes the action in its [-1, 1] scaled space: Hopper's box is [-1, 1]
        return model.critic.q1_forward(obs, act)

    class _Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % s["eval_every"] == 0:
                t0 = time.perf_counter()
                row = evaluate_policy(policy, critic, seed, eval_env)
                eval_time[0] += time.perf_counter() - t0
                curve.append({"frames": self.num_timesteps, **row})
            return True

    model.learn(total_timesteps=frames, callback=_Eval())
    import stable_baselines3

    return {
        "curve": curve,
        "wall_s": time.perf_counter() - started,
        "eval_s": eval_time[0],
        "updates": int(model._n_updates),
        "version": f"stable-baselines3 {stable_baselines3.__version__}",
    }


# ------------------------------------------------------------------------------------------ project


def require_complete(result: dict, run_dir: Path) -> None:
    """Refuses a run that stopped early: a SIGTERM makes ``train`` return ``interrupted``, not raise.

    Without this, a job stopped on purpose (or by the machine going away) would leave a JSON whose
    curve ends where it stopped, and ``train`` would then skip it as finished.
    """
    if result["status"] != "complete":
        raise RuntimeError(
            f"{run_dir} stopped at {result['frames']} frames ({result['status']}): no JSON written; "
            "train again to resume it from its last checkpoint."
        )


def train_project(algo: str, seed: int, frames: int, workdir: Path) -> dict:
    """The project's real trainer (``run.py``'s ``train``) at ``SETTINGS``; its own evaluations."""
    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers import train

    run_dir = workdir / f"project-{algo}-seed{seed}"
    started = time.perf_counter()
    result = train(compose_config(project_overrides(algo, seed, frames)), run_dir)
    require_complete(result, run_dir)
    wall = time.perf_counter() - started
    curve = _project_curve(run_dir / "metrics.csv")
    import torchrl

    return {
        "curve": curve,
        "wall_s": wall,
        "update_s": result["update_time_s"],
        "collect_s": result["collect_time_s"],
        "updates": result["updates"],
        "run_dir": str(run_dir),
        "version": f"torchrl_robust (torchrl {torchrl.__version__})",
    }


def _project_curve(metrics_csv: Path) -> list[dict]:
    rows: dict[int, dict] = {}
    names = {"eval/return": "return", "eval/q_bias_ratio": "q_bias_ratio", "eval/q_mean": "q_mean"}
    names |= {"eval/mc_return": "mc_return", "eval/episode_length": "episode_length"}
    for line in metrics_csv.read_text().splitlines()[1:]:
        step, key, value = line.split(",")
        if key in names:
            rows.setdefault(int(step), {"frames": int(step)})[names[key]] = float(value)
    return [rows[k] for k in sorted(rows)]


# ---------------------------------------------------------------------------------------------- jobs


def _job(impl: str, algo: str, seed: int, frames: int, out: str, workdir: str) -> str:
    torch.set_num_threads(1)
    Path(out).mkdir(parents=True, exist_ok=True)
    path = Path(out) / f"{impl}-{algo}-seed{seed}.json"
    if path.exists():
        return f"{path} exists: skipped"
    started = time.time()
    if impl == "sb3":
        body = train_sb3(algo, seed, frames)
    else:
        body = train_project(algo, seed, frames, Path(workdir))
    payload = {
        "impl": impl, "algo": algo, "seed": seed, "frames": frames, "env": ENV, "settings": SETTINGS,
        "started_at": started, "finished_at": time.time(), "machine": _machine(), **body,
    }  # fmt: skip
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    tmp.replace(path)  # a job's file exists only once it is whole
    return f"{path}: {body['curve'][-1]['return']:.0f} at {frames} frames, {body['wall_s'] / 60:.1f} min"


def _machine() -> dict:
    return {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
        "python": platform.python_version(),
    }


def cmd_train(args) -> None:
    Path(args.out).mkdir(parents=True, exist_ok=True)
    # interleaved, so two processes side by side run one project and one SB3 job
    jobs = [(i, a, s) for s in args.seeds for a in args.algo for i in args.impl]
    with ProcessPoolExecutor(args.jobs, initializer=die_with_parent) as pool:
        futures = [pool.submit(_job, i, a, s, args.frames, args.out, args.workdir) for i, a, s in jobs]
        for f in futures:
            print(f.result(), flush=True)


def cmd_check_eval(args) -> None:
    """The project's evaluation env starts episode e where this script's evaluator does."""
    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers.factories import make_env

    cfg = compose_config(project_overrides("td3", args.seed, 1000))
    env, plain = make_env(cfg.env, 0.0), gym.make(ENV)
    worst = 0.0
    for s in eval_seeds(args.seed):
        env.set_seed(s)
        ours = env.reset()["observation"].numpy()
        worst = max(worst, float(np.abs(ours - _initial_obs(plain, s)).max()))
    print(f"largest initial-observation difference over {len(eval_seeds(args.seed))} seeds: {worst:.3g}")
    if worst > 1e-6:
        sys.exit(1)


# -------------------------------------------------------------------------------------------- report


def _ci(x: np.ndarray) -> tuple[float, float, float]:
    mean = float(np.mean(x))
    if len(x) < 2:
        return mean, float("nan"), float("nan")
    half = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x)))
    return mean, mean - half, mean + half


def load_runs(folder: Path) -> list[dict]:
    """Every finished job's JSON in ``folder`` (``*.json`` written by ``train``)."""
    runs = []
    for p in sorted(folder.glob("*-seed*.json")):
        runs.append(json.loads(p.read_text()))
    if not runs:
        raise SystemExit(f"no finished jobs (<impl>-<algo>-seed<s>.json) in {folder}: run `train` first.")
    return runs


def summarise(runs: list[dict]) -> dict:
    """Per implementation and algorithm: the mean curve with a 95% t band, and the table at ``MARKS``."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in runs:
        groups.setdefault((r["impl"], r["algo"]), []).append(r)
    curves, table = {}, []
    for (impl, algo), rs in sorted(groups.items()):
        frames = sorted(set.intersection(*({row["frames"] for row in r["curve"]} for r in rs)))
        by_seed = [{row["frames"]: row for row in r["curve"]} for r in rs]
        band = [_ci(np.array([b[f]["return"] for b in by_seed])) for f in frames]
        curves[f"{impl}/{algo}"] = {
            "frames": frames,
            "mean": [b[0] for b in band],
            "ci": [[b[1], b[2]] for b in band],
            "seeds": [r["seed"] for r in rs],
            "wall_s": [r["wall_s"] for r in rs],
            # a job paused or crowded on purpose says so in its JSON: its wall time is no speed figure
            "notes": [r.get("note") for r in rs],
        }
    for algo in sorted({a for _, a in groups}):
        for mark in MARKS:
            row = {"algo": algo, "frames": mark}
            values = {}
            for impl in ("project", "sb3"):
                rs = groups.get((impl, algo), [])
                vals = [
                    next((c for c in r["curve"] if c["frames"] == mark), None) for r in rs
                ]  # a run shorter than the mark has no value there
                vals = [v for v in vals if v is not None]
                values[impl] = np.array([v["return"] for v in vals])
                mean, lo, hi = _ci(values[impl]) if len(vals) else (float("nan"),) * 3
                q = [v["q_bias_ratio"] for v in vals if v.get("q_bias_ratio") is not None]
                row[impl] = {"n": len(vals), "mean": mean, "ci": [lo, hi],
                             "hops": sum(gait(v) == "hops" for v in vals),
                             "q_bias_ratio_median": float(np.median(q)) if q else float("nan")}  # fmt: skip
            if len(values["project"]) >= 2 and len(values["sb3"]) >= 2:
                row["welch_p"] = float(
                    stats.ttest_ind(values["project"], values["sb3"], equal_var=False).pvalue
                )
            else:
                row["welch_p"] = float("nan")
            table.append(row)
    return {"curves": curves, "table": table}


def _fmt(cell: dict) -> str:
    if not cell["n"]:
        return "–"
    lo, hi = cell["ci"]
    band = f" [{lo:,.0f}, {hi:,.0f}]" if np.isfinite(lo) else ""
    q = cell["q_bias_ratio_median"]
    return f"{cell['mean']:,.0f}{band} (n = {cell['n']}, {cell['hops']} hop, Q/MC {q:.2f})"


def markdown(summary: dict, command: str) -> str:
    """The table as Markdown: return at each mark, 95% t interval over seeds, Welch's p."""
    lines = [
        f"Hopper-v4, {SETTINGS['cells'][0]}-{SETTINGS['cells'][1]} ReLU, the field's settings "
        "(`benchmarks/reference_parity.py`); mean deterministic return of 10 episodes per run, "
        "mean over runs [95% t interval], runs that hop (mean episode over 500 steps at over 2 a step), "
        "median Q/MC of the first critic; p: Welch's t test, project vs SB3.",
        "",
        "| algorithm | frames | project | Stable-Baselines3 | Welch p |",
        "|---|---|---|---|---|",
    ]
    for row in summary["table"]:
        p = f"{row['welch_p']:.2f}" if np.isfinite(row["welch_p"]) else "–"
        cells = [row["algo"].upper(), f"{row['frames'] // 1000}k", _fmt(row["project"]), _fmt(row["sb3"]), p]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Wall time per run (one torch thread, two runs side by side on a 2-core machine):", ""]
    for name, c in summary["curves"].items():
        walls = ", ".join(
            f"seed {s}: {w / 60:.0f} min" + (f" ({note})" if note else "")
            for s, w, note in zip(c["seeds"], c["wall_s"], c.get("notes", [None] * len(c["seeds"])))
        )
        lines.append(f"- {name}: {walls}")
    lines += ["", "Command:", "", "```bash", command, "```", ""]
    return "\n".join(lines)


def plot(summary: dict, path: Path) -> None:
    """The mean curves with their 95% bands, overlaid, one panel per algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos = sorted({k.split("/")[1] for k in summary["curves"]})
    fig, axes = plt.subplots(1, len(algos), figsize=(6 * len(algos), 4), squeeze=False)
    colours = {"project": "tab:blue", "sb3": "tab:orange"}
    labels = {"project": "torchrl_robust", "sb3": "Stable-Baselines3"}
    for ax, algo in zip(axes[0], algos):
        for impl in ("project", "sb3"):
            c = summary["curves"].get(f"{impl}/{algo}")
            if c is None:
                continue
            x = np.array(c["frames"]) / 1000
            n = len(c["seeds"])
            label = f"{labels[impl]} ({n} seed{'s' if n != 1 else ''})"
            ax.plot(x, c["mean"], color=colours[impl], label=label)
            lo, hi = np.array(c["ci"]).T
            if np.isfinite(lo).any():
                ax.fill_between(x, lo, hi, color=colours[impl], alpha=0.2, linewidth=0)
        ax.set(title=f"{algo.upper()}, Hopper-v4, 256-256", xlabel="env frames (k)", ylabel="eval return")
        ax.axhline(1000, color="grey", linestyle=":", linewidth=1)
        ax.legend(loc="upper left", frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def cmd_report(args) -> None:
    runs = load_runs(Path(args.folder))
    summary = summarise(runs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/reference_parity.py " + " ".join(args.command_line)
    (out / "results.md").write_text(markdown(summary, command))
    runs_slim = [{k: v for k, v in r.items() if k != "run_dir"} for r in runs]  # a temp path
    (out / "results.json").write_text(json.dumps({"summary": summary, "runs": runs_slim}, indent=1))
    plot(summary, out / "curves.png")
    print(markdown(summary, command))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train jobs, one JSON each")
    t.add_argument("--impl", nargs="+", choices=("project", "sb3"), default=["project", "sb3"])
    t.add_argument("--algo", nargs="+", choices=("td3", "ddpg"), default=["td3"])
    t.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    t.add_argument("--frames", type=int, default=300_000)
    t.add_argument("--jobs", type=int, default=2, help="processes side by side (one torch thread each)")
    t.add_argument("--out", default=None, help="folder for the jobs' JSON (default: a temp dir)")
    t.add_argument("--workdir", default=None, help="the project's run folders (default: a temp dir)")
    c = sub.add_parser("check-eval", help="the project's eval env starts where this evaluator does")
    c.add_argument("--seed", type=int, default=0)
    r = sub.add_parser("report", help="curves, table and JSON from a folder of finished jobs")
    r.add_argument("folder")
    r.add_argument("--out", default="benchmarks/reference_parity")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    args.command_line = argv
    if args.cmd == "train":
        args.out = args.out or tempfile.mkdtemp(prefix="reference-parity-")
        args.workdir = args.workdir or tempfile.mkdtemp(prefix="reference-parity-runs-")
        cmd_train(args)
    elif args.cmd == "check-eval":
        cmd_check_eval(args)
    else:
        cmd_report(args)


if __name__ == "__main__":
    main()
