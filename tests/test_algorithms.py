"""Algorithms as objects: each builds its adversary, losses, schedule and label; no name switches."""

import ast
from pathlib import Path

import pytest
import torch
from conftest import make_critic, tiny_run
from torchrl.data import Bounded

from torchrl_robust import VertexAdversaryModule
from torchrl_robust.algorithms import ALGORITHMS, RUN_INFO_KEYS, label_of, make_algorithm
from torchrl_robust.config import ALGO_CONFIGS, compose_config
from torchrl_robust.objectives import (
    ARDDPGAdversaryLoss,
    ARSACAdversaryLoss,
    ARTD3AdversaryLoss,
    RobustDDPGLoss,
    RobustSACLoss,
    RobustTD3Loss,
)
from torchrl_robust.trainers.factories import make_exploration_policy
from torchrl_robust.trainers.trainer import Trainer

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_robust"
TINY = [*tiny_run(env="Pendulum-v1", cells=(8,)), "logger=none"]


def test_every_schema_has_an_algorithm_and_a_config_file():
    assert set(ALGORITHMS) == set(ALGO_CONFIGS)
    conf = PACKAGE.parent / "conf" / "algo"
    for name, cls in ALGORITHMS.items():
        assert cls.config_class is ALGO_CONFIGS[name]
        assert (conf / f"{name}.yaml").exists()


@pytest.mark.parametrize(
    ("overrides", "adversary", "adversary_loss", "label", "train_alpha", "loss"),
    [
        (["algo=ddpg"], type(None), type(None), "DDPG", 0.0, RobustDDPGLoss),
        (["algo=ar_ddpg_10"], torch.nn.Module, ARDDPGAdversaryLoss, "AR-DDPG (10:1)", 0.2, RobustDDPGLoss),
        (["algo=ar_ddpg", "algo.schedule=alternate"], torch.nn.Module, ARDDPGAdversaryLoss,
         "AR-DDPG (1:1, alternate)", 0.2, RobustDDPGLoss),
        (["algo=ear_ddpg"], VertexAdversaryModule, type(None), "EAR-DDPG", 0.2, RobustDDPGLoss),
        (["algo=td3"], type(None), type(None), "TD3", 0.0, RobustTD3Loss),
        (["algo=ar_td3"], torch.nn.Module, ARTD3AdversaryLoss, "AR-TD3 (1:1)", 0.2, RobustTD3Loss),
        (["algo=ear_td3"], VertexAdversaryModule, type(None), "EAR-TD3", 0.2, RobustTD3Loss),
        (["algo=sac"], type(None), type(None), "SAC", 0.0, RobustSACLoss),
        (["algo=ar_sac"], torch.nn.Module, ARSACAdversaryLoss, "AR-SAC (1:1)", 0.2, RobustSACLoss),
        (["algo=ear_sac"], VertexAdversaryModule, type(None), "EAR-SAC", 0.2, RobustSACLoss),
    ],
)  # fmt: skip
def test_trainer_builds_what_the_algorithm_says(
    tmp_path, overrides, adversary, adversary_loss, label, train_alpha, loss
):
    cfg = compose_config([*TINY, "alpha=0.2", *overrides])
    trainer = Trainer(cfg, tmp_path)
    algo = trainer.algorithm
    assert algo.label == label == label_of({"algo": cfg.algo.name, **algo.run_info()})
    assert isinstance(trainer.agent.adversary, adversary)
    assert isinstance(trainer.adversary_loss, adversary_loss)
    assert isinstance(trainer.loss, loss)
    assert ("adversary" in trainer.optimisers) == algo.learned_adversary
    assert trainer.alpha.value == trainer.loss.alpha == train_alpha
    # the test-time attack exists for every algorithm, at the configured α (DDPG included)
    assert isinstance(trainer.agent.attack, VertexAdversaryModule) and trainer.agent.attack.alpha == 0.2
    policy = make_exploration_policy(cfg, trainer.agent)
    td = policy(trainer.env.reset())
    assert ("adversary_action" in td.keys()) == (trainer.agent.adversary is not None)
    assert set(algo.run_info(trainer.agent.adversary)) == set(RUN_INFO_KEYS)


def test_ear_run_info_reports_the_search_actually_run():
    algo = make_algorithm(compose_config([*TINY, "algo=ear_ddpg", "algo.search=auto"]).algo)
    assert algo.run_info()["search"] == "auto"
    adv = VertexAdversaryModule(make_critic(3, 2), Bounded(-torch.ones(2), torch.ones(2)), search="auto")
    assert algo.run_info(adv)["search"] == "exhaustive"


def _name_literals(tree: ast.AST) -> list[ast.Constant]:
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
    }
    schema_names = {  # ``name: str = "ddpg"`` in a schema dataclass
        id(node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.AnnAssign) and node.value is not None
    }
    return [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and node.value in ALGORITHMS
        and id(node) not in docstrings | schema_names
    ]


def test_no_algorithm_name_switches_outside_the_algorithm_objects():
    """Algorithm names appear as code only in algorithms/ (and as the schemas' ``name`` defaults)."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("algorithms/"):
            continue
        for node in _name_literals(ast.parse(path.read_text())):
            offenders.append(f"{rel}:{node.lineno}: {node.value!r}")
    assert not offenders, "algorithm-name switches:\n" + "\n".join(offenders)
