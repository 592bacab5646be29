"""bf16 screening vs exact exhaustive search: agreement rate and time per call.

    python benchmarks/vertex_screen.py [--run-dir <trained run>]

Critic: the trainer's default 400-300 SiLU critic, randomly initialised, or the
critic of a trained run (``--run-dir``, Hopper-v4 observations from its env).
Batch 128, α = 0.1, 1 thread.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from torchrl_robust import VertexAdversaryModule
from torchrl_robust.config import NetworkConfig
from torchrl_robust.trainers.factories import make_critic


def _time(module, td, reps):
    module(td.clone())
    start = time.perf_counter()
    for _ in range(reps):
        module(td.clone())
    return 1e3 * (time.perf_counter() - start) / reps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", default="3,6,8")
    parser.add_argument("--top-k", default="1,2,4")
    parser.add_argument("--run-dir", default=None, help="use this run's trained critic (its own N only)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cases = []
    if args.run_dir:
        from torchrl_robust.evaluation.grid import load_run

        _, env, agent = load_run(args.run_dir, perturbable=False)
        rollout = env.rollout(128, agent.actor, break_when_any_done=False)
        td = rollout.select("observation").clone()
        with torch.no_grad():
            td = agent.actor(td)
        cases.append((agent.critic, agent.spec, td.select("observation", "action"), "trained"))
    else:
        for n in map(int, args.dims.split(",")):
            obs_dim = {3: 11, 6: 17, 8: 27}.get(n, 11)
            critic = make_critic(NetworkConfig())
            td = TensorDict(
                {"observation": torch.randn(128, obs_dim), "action": torch.rand(128, n) * 2 - 1}, [128]
            )
            critic(td.clone())
            cases.append((critic, Bounded(-torch.ones(n), torch.ones(n)), td, "random init"))
    for critic, spec, td, kind in cases:
        n = spec.shape[-1]
        exact = VertexAdversaryModule(critic, spec, 0.1)
        reference = exact(td.clone())["adversary_action"]
        reps = 20 if n < 8 else 3
        line = f"N={n} ({kind}): exact {_time(exact, td, reps):.2f} ms"
        for k in map(int, args.top_k.split(",")):
            screened = VertexAdversaryModule(critic, spec, 0.1, screen="bf16", screen_top_k=k)
            agree = (screened(td.clone())["adversary_action"] == reference).all(-1).float().mean().item()
            line += f" | bf16 top-{k}: {_time(screened, td, reps):.2f} ms, agrees {agree:.1%}"
        print(line)


if __name__ == "__main__":
    main()
