"""Bug or settings? The project's DDPG against a single-file hand-written DDPG at identical settings.

    python benchmarks/learning_parity.py --frames 60000 --seeds 0 1 2 --out benchmarks/results_parity.json

Both sides: Hopper-v4, actor and critic 64-64 (ReLU actor with tanh into the box, SiLU critic),
Adam 1e-4 / 5e-4, batch 128, γ 0.99, τ 0.005, reward × 0.01 in the update, Gaussian σ 0.1 on the
executed action (clipped to the box), 10k uniform-random frames, one gradient step per frame,
truncation bootstraps and termination does not, 1 torch thread. The project side is the real
``train()`` with ``algo=ddpg`` (α = 0, no adversary); the hand-written side is plain PyTorch and
gymnasium (no TorchRL, no tensordict): ``hand_ddpg`` below.

Each finished policy is then measured the same way for both sides, on the same evaluation env
seeds: the nominal return of ``--eval-episodes`` deterministic episodes and the critic's
calibration on those episodes' states (``critic_calibration``: ``Q(s, π(s))`` against the realised
discounted return in the update's units, counting only the states whose return is known). The
table gives means over seeds with 95% t intervals and Welch's t test between the sides (scipy).
This is a benchmark, not a test: it prints numbers and writes JSON.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")

import gymnasium as gym
import numpy as np
import torch
from scipy import stats
from torch import nn

from torchrl_robust.trainers.evaluation import Episode, critic_calibration

CELLS = (64, 64)
EVAL_SEED = 1_000_003


def _mlp(sizes, activation, out=None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
    if out is not None:
        layers.append(out())
    return nn.Sequential(*layers)


def hand_ddpg(seed: int, frames: int, random_frames: int) -> tuple:
    """The reference: DDPG in ~40 lines of PyTorch. Returns ``(policy, critic)`` as plain callables."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("Hopper-v4")
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = torch.as_tensor(env.action_space.low), torch.as_tensor(env.action_space.high)
    actor = _mlp([n_obs, *CELLS, n_act], nn.ReLU, nn.Tanh)
    critic = _mlp([n_obs + n_act, *CELLS, 1], nn.SiLU)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    opt_a, opt_c = torch.optim.Adam(actor.parameters(), 1e-4), torch.optim.Adam(critic.parameters(), 5e-4)

    def act(net, s):
        return low + (net(s) + 1) / 2 * (high - low)

    buf = {
        k: torch.zeros(frames, d) for k, d in (("s", n_obs), ("a", n_act), ("r", 1), ("s2", n_obs), ("t", 1))
    }
    obs, _ = env.reset(seed=seed)
    for step in range(frames):
        s = torch.as_tensor(obs, dtype=torch.float32)
        if step < random_frames:
            a = torch.as_tensor(env.action_space.sample(), dtype=torch.float32)
        else:
            with torch.no_grad():
                a = (act(actor, s) + 0.1 * torch.randn(n_act)).clamp(low, high)
        nxt, r, term, trunc, _ = env.step(a.numpy())
        for key, value in (("s", s), ("a", a), ("r", r * 0.01), ("s2", nxt), ("t", float(term))):
            buf[key][step] = torch.as_tensor(value, dtype=torch.float32)
        obs = nxt if not (term or trunc) else env.reset()[0]
        if step < random_frames:
            continue
        i = torch.as_tensor(rng.integers(0, step + 1, 128))
        bs, ba, br, bs2, bt = (buf[k][i] for k in ("s", "a", "r", "s2", "t"))
        with torch.no_grad():
            y = br + 0.99 * (1 - bt) * critic_t(torch.cat([bs2, act(actor_t, bs2)], -1))
        loss_c = (critic(torch.cat([bs, ba], -1)) - y).pow(2).mean()
        opt_c.zero_grad()
        loss_c.backward()
        opt_c.step()
        loss_a = -critic(torch.cat([bs, act(actor, bs)], -1)).mean()
        opt_a.zero_grad()
        loss_a.backward()
        opt_a.step()
        with torch.no_grad():
            for net, tgt in ((actor, actor_t), (critic, critic_t)):
                for p, pt in zip(net.parameters(), tgt.parameters()):
                    pt.lerp_(p, 0.005)
    env.close()
    return (lambda s: act(actor, s)), (lambda s, a: critic(torch.cat([s, a], -1)))


def project_ddpg(seed: int, frames: int, random_frames: int, workdir: str) -> tuple:
    """The project's trainer at the same settings; returns its actor and critic as plain callables."""
    from tensordict import TensorDict

    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers import train
    from torchrl_robust.trainers.runs import load_run

    cells = f"[{','.join(map(str, CELLS))}]"
    overrides = [
        "algo=ddpg", f"seed={seed}", "env=Hopper-v4", f"train.total_frames={frames}",
        f"train.init_random_frames={random_frames}", "train.eval_every=0", "logger=csv",
        f"network.actor_cells={cells}", f"network.critic_cells={cells}", "threads=1",
    ]  # fmt: skip
    run_dir = Path(workdir) / f"project-{seed}"
    result = train(compose_config(overrides), run_dir)
    _, _, agent = load_run(run_dir, perturbable=False)

    def policy(s):
        return agent.actor(TensorDict({"observation": s}, s.shape[:-1]))["action"]

    def q(s, a):
        return agent.critic(TensorDict({"observation": s, "action": a}, s.shape[:-1]))["state_action_value"]

    return policy, q, result


@torch.no_grad()
def measure(policy, critic, episodes: int) -> dict:
    """Nominal return and calibration on the shared evaluation seeds (plain gymnasium, both sides)."""
    env = gym.make("Hopper-v4")
    runs = []
    for e in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + e)
        states, actions, rewards, term = [], [], [], False
        while True:
            s = torch.as_tensor(obs, dtype=torch.float32)
            a = policy(s)
            obs, r, term, trunc, _ = env.step(a.numpy())
            states.append(s), actions.append(a), rewards.append(r)
            if term or trunc:
                break
        q = critic(torch.stack(states), torch.stack(actions)).reshape(-1).double().numpy()
        runs.append(Episode(float(np.sum(rewards)), len(rewards), bool(term), np.asarray(rewards), q))
    env.close()
    calibration = critic_calibration(runs, gamma=0.99, reward_scale=0.01)
    return {
        "return": float(np.mean([r.ret for r in runs])),
        "episode_length": float(np.mean([r.length for r in runs])),
        **{k: float(v) for k, v in calibration.items()},
    }


def _job(side: str, seed: int, args) -> dict:
    torch.set_num_threads(1)
    started = time.perf_counter()
    if side == "hand":
        policy, critic = hand_ddpg(seed, args.frames, args.random_frames)
        extra = {}
    else:
        policy, critic, result = project_ddpg(seed, args.frames, args.random_frames, args.workdir)
        extra = {
            "sec_per_1k_steps": result["sec_per_1k_steps"],
            "final_q_bias_ratio": result["final_q_bias_ratio"],
        }
    out = measure(policy, critic, args.eval_episodes)
    return {"side": side, "seed": seed, "wall_s": time.perf_counter() - started, **out, **extra}


def _ci(values: list[float]) -> tuple[float, float, float]:
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if len(x) < 2:
        return mean, float("nan"), float("nan")
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return mean, mean - half, mean + half


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=60_000)
    parser.add_argument("--random-frames", type=int, default=10_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2, help="processes (one job per side × seed)")
    parser.add_argument("--workdir", default=None, help="where the project runs go (default: a temp dir)")
    parser.add_argument("--out", default=None, help="JSON file for the per-run rows and the table")
    args = parser.parse_args()
    args.workdir = args.workdir or tempfile.mkdtemp(prefix="parity-")
    jobs = [(side, seed) for seed in args.seeds for side in ("project", "hand")]  # interleaved
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(_job, *zip(*jobs), [args] * len(jobs)))
    table = {}
    for metric in ("return", "episode_length", "q_mean", "mc_return", "q_bias", "q_bias_ratio"):
        sides = {side: [r[metric] for r in rows if r["side"] == side] for side in ("project", "hand")}
        welch = stats.ttest_ind(sides["project"], sides["hand"], equal_var=False)
        table[metric] = {
            **{side: dict(zip(("mean", "ci_low", "ci_high"), _ci(v))) for side, v in sides.items()},
            "welch_p": float(welch.pvalue),
        }
    print(
        f"\nHopper-v4, {args.frames} frames, seeds {args.seeds}, 64-64 nets, 1 thread, "
        f"{platform.machine()} ({os.cpu_count()} cores)"
    )
    print(f"{'metric':<15} {'project DDPG':>30} {'hand-written DDPG':>30} {'Welch p':>8}")
    for metric, t in table.items():
        cells = [
            f"{t[s]['mean']:.3g} [{t[s]['ci_low']:.3g}, {t[s]['ci_high']:.3g}]" for s in ("project", "hand")
        ]
        print(f"{metric:<15} {cells[0]:>30} {cells[1]:>30} {t['welch_p']:>8.3f}")
    for r in rows:
        print(
            f"  {r['side']:<8} seed {r['seed']}: return {r['return']:.1f}, length {r['episode_length']:.0f}, "
            f"q {r['q_mean']:.3g} vs realised {r['mc_return']:.3g} (x{r['q_bias_ratio']:.2f}), "
            f"{r['wall_s']:.0f} s"
        )
    if args.out:
        payload = {"args": {k: v for k, v in vars(args).items()}, "rows": rows, "table": table}
        Path(args.out).write_text(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
