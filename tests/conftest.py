import os

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("RL_WARNINGS", "False")

import pytest
import torch
from torchrl.data import Bounded
from torchrl.modules import MLP, Actor, ValueOperator

torch.set_num_threads(1)

# The files that take longest, longest first (pytest --durations, summed per file, in the default suite and
# the slow set): `--dist loadfile` hands files to the workers in collection order, so starting these first
# keeps one worker from being left alone with a long file at the end. The rest keep their order.
LONGEST_FIRST = (
    "test_study_v2.py", "test_study_v3.py", "test_train_cli.py", "test_report.py", "test_evaluation.py",
    "test_compile.py", "test_reliability.py", "test_docs.py", "test_main_job.py", "test_seed_stack.py",
)  # fmt: skip


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # a stable sort


def random_box(n: int, generator: torch.Generator) -> Bounded:
    """A random asymmetric box: low in [-2, 0.5), width in [0.2, 2.2)."""
    low = torch.rand(n, generator=generator) * 2.5 - 2.0
    high = low + 0.2 + 2.0 * torch.rand(n, generator=generator)
    return Bounded(low=low, high=high)


def make_critic(
    n_obs: int, n_act: int, cells=(32, 32), activation=torch.nn.Tanh, keys=("observation", "action")
):
    return ValueOperator(
        MLP(in_features=n_obs + n_act, out_features=1, num_cells=list(cells), activation_class=activation),
        in_keys=list(keys),
        out_keys=["state_action_value"],
    )


def make_actor(n_obs: int, spec: Bounded, out_key="action", cells=(32,)):
    # safe=True projects onto the box: the vertex search refuses protagonist actions outside it
    return Actor(
        MLP(in_features=n_obs, out_features=spec.shape[-1], num_cells=list(cells)),
        spec=spec,
        in_keys=["observation"],
        out_keys=[out_key],
        safe=True,
    )


@pytest.fixture
def generator():
    return torch.Generator().manual_seed(0)


def tiny_run(
    *,
    env: str = "Hopper-v4",
    frames: int = 600,
    random_frames: int = 300,
    cells: tuple[int, ...] = (16,),
    batch: int = 32,
    eval_every: int = 0,
    eval_episodes: int = 1,
    **train,
) -> list[str]:
    """Hydra overrides for a run of seconds: a short budget, tiny networks, small batches.

    The one definition the CLI, evaluation, report and trainer tests share; ``train`` adds
    ``train.<key>=<value>`` overrides (e.g. ``checkpoint_every=1000``).
    """
    cell_list = "[" + ",".join(map(str, cells)) + "]"
    return [
        f"env={env}", f"train.total_frames={frames}", f"train.init_random_frames={random_frames}",
        f"train.eval_every={eval_every}", f"train.eval_episodes={eval_episodes}",
        f"network.actor_cells={cell_list}", f"network.critic_cells={cell_list}", f"optim.batch_size={batch}",
        *(f"train.{key}={value}" for key, value in train.items()),
    ]  # fmt: skip


@pytest.fixture
def tiny_overrides():
    """:func:`tiny_run`'s default overrides (call ``tiny_run(...)`` for other sizes)."""
    return tiny_run()


def main_job_time() -> tuple[float, float]:
    """``(seconds per 1k learning frames, hours)`` of the main job, from the EAR-DDPG benchmark row.

    The benchmark must have run at today's defaults (its ``settings``), and the hours count the main
    job's learning frames only (its budget less the uniform-random ones), both as ``run.py`` composes them.
    """
    import json
    import sys
    from pathlib import Path

    from torchrl_robust.config import compose_config

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "benchmarks"))
    try:
        from train_speed import _settings
    finally:
        sys.path.pop(0)
    bench = json.loads((root / "benchmarks" / "results_hopper_cpu.json").read_text())
    cfg = compose_config(["algo=ear_ddpg", "env=Hopper-v4", "alpha=0.1"])
    assert bench["meta"].get("settings") == _settings(cfg), "results_hopper_cpu.json ran at other defaults"
    rate = next(r["sec_per_1k_median"] for r in bench["rows"] if r["case"] == "ear")
    learning = cfg.train.total_frames - cfg.train.init_random_frames
    return rate, rate * learning / 1000 / 3600
