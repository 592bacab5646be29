"""Bound copies (``objectives.bound``): step after step, the losses compute what swapped networks do."""

import contextlib
from copy import deepcopy

import pytest
import torch
from conftest import make_actor, make_critic
from tensordict import TensorDict
from test_losses import N_ACT, N_OBS, SPEC, batch
from torchrl.objectives import SoftUpdate
from torchrl.objectives.utils import ValueEstimators

from torchrl_robust import RobustDDPGLoss, RobustTD3Loss, VertexAdversaryModule
from torchrl_robust.objectives import bound, robust_ddpg, robust_sac, robust_td3


@contextlib.contextmanager
def _swapped_only(loss, name, network, params):
    with params.to_module(network, preserve_module_state=False):
        yield network


def _sac_loss(adversary: str):
    import test_sac

    actor, critic, network = test_sac.nets()
    kind = {"none": "none", "network": "network", "vertex": "exhaustive"}[adversary]
    alpha = 0.0 if adversary == "none" else 0.2
    loss = test_sac.robust(kind, actor, critic, network, alpha=alpha, deactivate_vmap=True)
    loss.make_value_estimator(gamma=0.97)
    return loss, test_sac.batch


def _loss(family: str, adversary: str):
    """The family's loss against no adversary (α = 0), a network or the vertex search, and its batches."""
    if family == "sac":
        return _sac_loss(adversary)
    torch.manual_seed(0)
    actor, critic = make_actor(N_OBS, SPEC), make_critic(N_OBS, N_ACT)
    alpha = 0.0 if adversary == "none" else 0.2
    if adversary == "vertex":
        adv = VertexAdversaryModule(critic, SPEC, alpha)
    else:
        adv = make_actor(N_OBS, SPEC, out_key="adversary_action") if adversary == "network" else None
    if family == "ddpg":
        loss = RobustDDPGLoss(actor, critic, adversary=adv, alpha=alpha, delay_actor=True)
        loss.make_value_estimator(ValueEstimators.TD0, gamma=0.97)
    else:
        loss = RobustTD3Loss(
            actor, critic, adversary=adv, alpha=alpha, action_spec=SPEC, deactivate_vmap=True
        )
        loss.make_value_estimator(gamma=0.97)
    return loss, batch


def _train(loss, make_batch, steps=3):
    optimiser, target = torch.optim.Adam(loss.parameters(), lr=1e-2), SoftUpdate(loss, tau=0.3)
    outs = []
    for step in range(steps):
        torch.manual_seed(step)  # the batch's actions (the spec's draw), TD3's noise, SAC's samples
        data = make_batch(step)
        value, _ = loss.loss_value(data)
        actor, _ = loss.loss_actor(data)
        optimiser.zero_grad()
        (value + actor).backward()
        optimiser.step()
        target.step()
        outs.append((value.detach(), actor.detach()))
    return outs


def _expected_copies(family: str, adversary: str) -> set[str]:
    if family == "ddpg":
        names = {"target_actor", "target_critic", "detached_critic"}
    else:
        names = {"target_actor", "target_critics", "detached_critics"}
    if family == "sac":  # its TD target samples the live actor: no target actor
        names -= {"target_actor"}
    if adversary == "network":
        names |= {"target_adversary", "detached_adversary"}
    if (
        adversary == "vertex"
    ):  # the target search: DDPG's reads the value network, swapped; the twins' their own
        names -= {"target_critic", "target_critics"}
    return names


@pytest.mark.parametrize("family", ["ddpg", "td3", "sac"])
@pytest.mark.parametrize("adversary", ["none", "network", "vertex"])
def test_bound_copies_compute_what_the_swapped_networks_compute(monkeypatch, family, adversary):
    loss, make_batch = _loss(family, adversary)
    swapped = deepcopy(loss)
    bound_outs = _train(loss, make_batch)
    assert set(loss.__dict__["_bound_copies"]) == _expected_copies(family, adversary)
    # the copies are read-only views: no weight gradient is computed or kept in them
    for _, copies in loss.__dict__["_bound_copies"].values():
        assert all(not p.requires_grad and p.grad is None for m in copies for p in m.parameters())
    monkeypatch.setattr(robust_ddpg, "bound_or_swapped", _swapped_only)
    monkeypatch.setattr(robust_td3, "bound_or_swapped", _swapped_only)
    for module in (robust_td3, robust_sac):
        monkeypatch.setattr(module, "bound_copies", lambda *args, **kwargs: None)
    swapped_outs = _train(swapped, make_batch)
    assert "_bound_copies" not in swapped.__dict__
    for step, (a, b) in enumerate(zip(bound_outs, swapped_outs, strict=True)):
        for x, y in zip(a, b, strict=True):
            torch.testing.assert_close(x, y, rtol=0, atol=0, msg=f"step {step}")
    for (key, x), y in zip(loss.state_dict().items(), swapped.state_dict().values(), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0, msg=key)


def test_bound_copies_follow_the_storage():
    net, owner = make_critic(N_OBS, N_ACT), torch.nn.Module()
    params = TensorDict.from_module(net).detach().clone()
    (first,) = bound.bound_copies(owner, "set", net, params)
    assert bound.bound_copies(owner, "set", net, params)[0] is first  # cached
    moved = params.double()  # a new storage (loss.to / .double()): new copies that hold it
    (second,) = bound.bound_copies(owner, "set", net, moved)
    assert second is not first and all(p.dtype == torch.float64 for p in second.parameters())
    stacked = torch.stack([params, params.clone().zero_()])  # TD3's twins: one copy per entry
    copies = bound.bound_copies(owner, "twins", net, stacked, per_entry=True)
    assert len(copies) == 2 and all(p.abs().sum() == 0 for p in copies[1].parameters())
