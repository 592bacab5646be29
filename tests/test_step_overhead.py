"""The per-step levers of issue 15 change the cost, not the arithmetic."""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.transforms import RenameTransform
from torchrl.objectives import SoftUpdate

from torchrl_robust.config import NetworkConfig, compose_config
from torchrl_robust.modules.networks import make_actor, make_critic
from torchrl_robust.objectives import ForeachSoftUpdate, RobustDDPGLoss
from torchrl_robust.trainers.factories import make_agent, make_env, make_optimisers, sample_batch


def _loss():
    spec = Bounded(-torch.ones(2), torch.ones(2))
    net = NetworkConfig(actor_cells=[8, 8], critic_cells=[8, 8], critic_layer_norm=True)
    actor, critic = make_actor(spec, net), make_critic(net)
    critic(actor(TensorDict({"observation": torch.randn(3, 4)}, [3])))
    return RobustDDPGLoss(actor, critic, alpha=0.0)


def test_foreach_soft_update_equals_torchrl_soft_update():
    mine = _loss()
    theirs = copy.deepcopy(mine)
    ours, reference = ForeachSoftUpdate(mine, tau=0.05), SoftUpdate(theirs, tau=0.05)
    for step in range(3):
        with torch.no_grad():  # move the live parameters, as an optimiser step would
            for loss in (mine, theirs):
                for p in loss.parameters():
                    p.add_(0.1 * (step + 1))
        ours.step()
        reference.step()
    a, b = mine.state_dict(), theirs.state_dict()
    assert a.keys() == b.keys()
    moved = 0
    for key in a:
        assert torch.allclose(a[key], b[key], atol=1e-7), key
        moved += key.startswith("target_") and not torch.equal(a[key], _loss().state_dict()[key])
    assert moved  # the targets did change


def _buffer(rows: int, transform=None) -> TensorDictReplayBuffer:
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=32, transform=transform)
    rb.extend(TensorDict({"x": torch.arange(float(rows)).unsqueeze(-1)}, [rows]))
    return rb


def test_sample_batch_reads_uniform_filled_rows():
    rb = _buffer(10)
    batch = sample_batch(rb)
    assert batch.batch_size == (32,) and set(batch.keys()) == set(rb.sample().keys())
    assert ((batch["x"] >= 0) & (batch["x"] < 10)).all()
    draws = torch.cat([sample_batch(rb)["x"] for _ in range(200)]).squeeze(-1)
    counts = torch.bincount(draws.long(), minlength=10).float()
    assert counts.min() > 0.7 * counts.mean()  # every filled row, about equally often
    # a buffer with a transform goes through buffer.sample(), so the transform still runs
    renamed = sample_batch(_buffer(10, RenameTransform(["x"], ["y"])))
    assert "y" in renamed.keys() and "x" not in renamed.keys()


def test_optimisers_are_fused_adam():
    cfg = compose_config(
        ["algo=ar_ddpg", "env=Pendulum-v1", "network.actor_cells=[8]", "network.critic_cells=[8]"]
    )
    env = make_env(cfg.env, 0.0)
    agent = make_agent(cfg, env, torch.device("cpu"))
    opts = make_optimisers(cfg, agent)
    assert set(opts) == {"actor", "critic", "adversary"}
    assert all(isinstance(o, torch.optim.Adam) and o.param_groups[0]["fused"] for o in opts.values())
