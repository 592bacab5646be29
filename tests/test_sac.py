"""The SAC family: RobustSACLoss, ARSACAdversaryLoss and the sac / ar_sac / ear_sac algorithms.

- at α = 0 the loss is TorchRL's ``SACLoss``, output by output and gradient by gradient (same draws);
- the searches (TD target, actor loss, collection) equal a by-hand enumeration of every vertex and
  both critics, and the actor's gradient is the enumeration's (Danskin, at the sampled action);
- gradients reach only the networks they should; TorchRL's loss contract, as for DDPG;
- the adversary, the collector, the attack and the checkpoints read the trained critics;
- one stacked update equals S single ones; real short Hopper runs of the three, and a seed-stacked one.
"""

from __future__ import annotations

import csv
import inspect
import itertools
import json
import re
from copy import deepcopy
from functools import partial
from pathlib import Path

import pytest
import torch
from conftest import tiny_run
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import SACLoss, SoftUpdate
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import ValueEstimators

from torchrl_robust import ARSACAdversaryLoss, RobustSACLoss, VertexAdversaryModule, mix_actions
from torchrl_robust.algorithms import ARSAC, EARSAC, SAC, label_of
from torchrl_robust.config import NetworkConfig, compose_config, validate_config
from torchrl_robust.modules.ensemble import stack_modules
from torchrl_robust.modules.networks import make_actor, make_critic, make_stochastic_actor
from torchrl_robust.trainers import CheckpointManager, SeedStackTrainer, load_run, train, train_seeds
from torchrl_robust.trainers.factories import make_exploration_policy
from torchrl_robust.trainers.seed_stack import seed_config, seed_run_dir
from torchrl_robust.trainers.trainer import Trainer

N_OBS, N_ACT, B = 5, 3, 24
# asymmetric, non-unit box: the TanhNormal's bounds, the vertices and the entropy target all read it
SPEC = Bounded(low=torch.tensor([-1.0, 0.0, -0.4]), high=torch.tensor([1.0, 2.0, 0.4]))
NET = NetworkConfig(actor_cells=[16], critic_cells=[16])
TINY = [
    "env=Pendulum-v1",
    "logger=none",
    "network.actor_cells=[8]",
    "network.critic_cells=[8]",
    "optim.batch_size=16",
]
KINDS = ("none", "exhaustive", "network")


def batch(seed=0, *, adversary=True, executed=True, alpha=0.1):
    g = torch.Generator().manual_seed(seed)
    idx = torch.arange(B).unsqueeze(-1)
    terminated, truncated = idx % 4 == 0, idx % 5 == 0
    low, width = SPEC.space.low, SPEC.space.high - SPEC.space.low
    action, adv = (low + width * torch.rand(B, N_ACT, generator=g) for _ in range(2))
    td = TensorDict(
        {
            "observation": torch.randn(B, N_OBS, generator=g),
            "action": action,
            ("next", "observation"): torch.randn(B, N_OBS, generator=g),
            ("next", "reward"): torch.randn(B, 1, generator=g),
            ("next", "terminated"): terminated,
            ("next", "truncated"): truncated,
            ("next", "done"): terminated | truncated,
        },
        [B],
    )
    if adversary:
        td["adversary_action"] = adv.sign().clamp(min=0) * width + low  # a vertex
    if executed:
        td["next", "executed_action"] = mix_actions(action, td.get("adversary_action", adv), alpha)
    return td


def nets(seed=0):
    """Actor, critic and adversary network, materialised; the same seed gives the same weights."""
    torch.manual_seed(seed)
    actor, critic = make_stochastic_actor(SPEC, NET), make_critic(NET)
    adversary = make_actor(SPEC, NET, out_key="adversary_action")
    td = TensorDict({"observation": torch.zeros(1, N_OBS)}, [1])
    with torch.no_grad():
        critic(actor(td.clone()))
        adversary(td.clone())
    return actor, critic, adversary


def robust(kind, actor, critic, adversary, alpha=0.3, **kwargs) -> RobustSACLoss:
    kwargs.setdefault("action_spec", SPEC)
    if kind == "none":
        return RobustSACLoss(actor, critic, alpha=alpha, **kwargs)
    if kind in ("exhaustive", "sign"):
        vertex = VertexAdversaryModule(critic, SPEC, alpha, search=kind)
        return RobustSACLoss(actor, critic, adversary=vertex, alpha=alpha, **kwargs)
    return RobustSACLoss(actor, critic, adversary=adversary, alpha=alpha, **kwargs)


def q_of(critic, params, obs, action):
    """One critic, by hand: ``params`` loaded into the module, a plain (non-vmapped) call."""
    with params.to_module(critic):
        td = TensorDict({"observation": obs, "action": action}, obs.shape[:-1])
        return critic(td)["state_action_value"].squeeze(-1)


def all_vertices():
    return torch.tensor(list(itertools.product(*zip(SPEC.space.low.tolist(), SPEC.space.high.tolist()))))


def twin_values(critic, params, obs, action, alpha):
    """``Q_i(s, mix(a, v))`` for both critics and every vertex: ``(2, B, 2^N)`` (differentiable in ``a``)."""
    vertices = all_vertices()
    mixed = mix_actions(action.unsqueeze(1), vertices, alpha)
    obs_v = obs.unsqueeze(1).expand(len(obs), len(vertices), obs.shape[-1])
    return torch.stack([q_of(critic, params[i], obs_v, mixed) for i in range(2)]), vertices


def moved(params) -> bool:
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in params)


# ---------------------------------------------------------------------- α = 0 is SACLoss


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"skip_done_states": True},
        {"reduction": "sum"},
        {"loss_function": "smooth_l1", "fixed_alpha": True},
        {"deactivate_vmap": True},  # the twins in a loop: the CPU default (algo.vmap_critics=null)
    ],
)
def test_alpha_zero_is_sacloss_exactly(kind, kwargs):
    kwargs = {"loss_function": "l2", "alpha_init": 0.4, **kwargs}
    ours, ref = sac_pair(kind, **kwargs)
    b = assert_pair_equal(ours, ref, batch(3, adversary=False, executed=False))
    # the pieces the trainer calls give the same numbers
    torch.manual_seed(11)
    loss_value, meta = ours.loss_value(batch(3, adversary=False, executed=False))
    torch.testing.assert_close(loss_value, b["loss_qvalue"], rtol=0, atol=0)
    assert meta["pred_value"].shape == (2, B)


def sac_pair(kind: str, **kwargs) -> tuple[RobustSACLoss, SACLoss]:
    """``RobustSACLoss`` at α = 0 and ``SACLoss`` on the same twins, targets (apart from the live ones,
    so a swap would show) and temperature."""
    ours = robust(kind, *nets(), alpha=0.0, **kwargs)
    actor, critic, _ = nets()
    ref = SACLoss(actor, critic, action_spec=SPEC, **kwargs)
    ours.load_state_dict(ref.state_dict(), strict=False)
    with torch.no_grad():
        for loss in (ours, ref):
            loss.target_qvalue_network_params.mul_(0.9)
    return ours, ref


def assert_pair_equal(ours, ref, data, estimator=ValueEstimators.TD0) -> TensorDict:
    """Both losses on copies of ``data`` with the same draws (TorchRL's sota backward: every loss term
    summed): every output, the input's td_error and every gradient equal to the bit. Returns ref's output."""
    outputs, grads = [], []
    for loss in (ours, ref):
        SoftUpdate(loss, tau=0.1)
        loss.make_value_estimator(estimator, gamma=0.97)
        d = data.clone()
        torch.manual_seed(11)  # the same draws of a' and a
        out = loss(d)
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        outputs.append((out, d))
        grads.append({n: p.grad for n, p in loss.named_parameters()})
    (a, data_a), (b, data_b) = outputs
    assert set(a.keys()) == set(b.keys())
    for key in b.keys():
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)
    assert set(data_a.keys(True, True)) == set(data_b.keys(True, True))  # the input changed alike
    torch.testing.assert_close(data_a["td_error"], data_b["td_error"], rtol=0, atol=0)
    ours_grads, ref_grads = grads
    assert set(ref_grads) <= set(ours_grads)
    assert all(n.startswith("adversary_network_params") for n in set(ours_grads) - set(ref_grads))
    for name, g in ref_grads.items():
        assert (g is None) == (ours_grads[name] is None), name
        if g is not None:
            torch.testing.assert_close(ours_grads[name], g, rtol=0, atol=0, msg=name)
    return b


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("estimator", [ValueEstimators.TD1, ValueEstimators.TDLambda])
def test_alpha_zero_is_sacloss_for_the_trajectory_estimators(kind, estimator):
    """TD(1) and TD(λ) read [B, T] trajectories: the same outputs and gradients as SACLoss's."""
    data = batch(5, adversary=False, executed=False).reshape(4, B // 4)
    assert_pair_equal(*sac_pair(kind), data, estimator)


@pytest.mark.parametrize("use_prioritized_weights", [False, True])
def test_prioritized_weights_are_sacloss_s(use_prioritized_weights):
    ours, ref = sac_pair("exhaustive", use_prioritized_weights=use_prioritized_weights)
    assert ours.use_prioritized_weights == use_prioritized_weights
    data = batch(6, adversary=False, executed=False)
    data["priority_weight"] = torch.linspace(0.1, 2.0, B)
    out = assert_pair_equal(ours, ref, data)
    torch.manual_seed(11)
    unweighted = ours(data.exclude("priority_weight"))["loss_qvalue"]
    assert torch.allclose(out["loss_qvalue"], unweighted) == (not use_prioritized_weights)


@pytest.mark.parametrize("family", ["ddpg", "td3", "sac"])
def test_adversary_losses_keyword_call_with_the_observation_only(family):
    """The adversary losses read the observation only: a keyword call must not take [B, n_obs] for the
    batch size (the networks' [B, n_act] outputs would not fit), and it gives the tensordict call's values."""
    from torchrl_robust import ARDDPGAdversaryLoss, ARTD3AdversaryLoss, RobustTD3Loss

    sac_actor, critic, adversary = nets()
    actor = make_actor(SPEC, NET)
    actor(TensorDict({"observation": torch.zeros(1, N_OBS)}, [1]))  # materialise the lazy layers
    if family == "ddpg":
        loss = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.3)
    elif family == "td3":
        td3 = RobustTD3Loss(actor, critic, adversary=adversary, alpha=0.3, action_spec=SPEC)
        loss = ARTD3AdversaryLoss(td3, adversary)
    else:
        loss = ARSACAdversaryLoss(robust("network", sac_actor, critic, adversary, 0.3), adversary)
    assert loss.in_keys == ["observation"]
    data = batch(7)
    torch.manual_seed(5)
    by_td = loss(data.clone())
    torch.manual_seed(5)
    loss_adversary, adversary_value = loss(observation=data["observation"])
    torch.testing.assert_close(loss_adversary, by_td["loss_adversary"], rtol=0, atol=0)
    torch.testing.assert_close(adversary_value, by_td["adversary_value"], rtol=0, atol=0)


def test_accepts_every_sacloss_argument():
    ours = inspect.signature(RobustSACLoss.__init__).parameters
    for name, param in inspect.signature(SACLoss.__init__).parameters.items():
        assert name in ours, name
        assert ours[name].kind == param.kind and ours[name].default == param.default, name


def test_gamma_raises_torchrl_deprecation_error():
    actor, critic, _ = nets()
    with pytest.raises(TypeError) as theirs:
        SACLoss(actor, critic, gamma=0.9)
    with pytest.raises(TypeError) as ours:
        RobustSACLoss(actor, critic, gamma=0.9)
    assert str(ours.value) == str(theirs.value)


# ---------------------------------------------------------------------- vertex search vs brute force


def test_td_target_vertex_is_the_brute_force_argmin_of_min_target_twins():
    actor, critic, _ = nets(1)
    alpha = 0.3
    loss = robust("exhaustive", actor, critic, None, alpha, alpha_init=0.5)
    loss.make_value_estimator(gamma=0.9)
    with torch.no_grad():  # targets apart from the live critics, the two apart from each other
        loss.target_qvalue_network_params.apply_(lambda p: p + 0.3 * torch.randn_like(p))
    data = batch(2, alpha=alpha)
    torch.manual_seed(5)
    _, meta = loss.loss_value(data)

    # by hand: the same draw of a' ~ π(·|s'), every vertex, both target critics
    torch.manual_seed(5)
    obs = data["next", "observation"]
    with torch.no_grad():
        next_action, log_prob = compute_rsample_log_prob(
            actor.get_dist(TensorDict({"observation": obs}, [B]))
        )
        q, vertices = twin_values(critic, loss.target_qvalue_network_params, obs, next_action, alpha)
    twin_min = q.min(0).values
    best_value, best = twin_min.min(-1)
    temperature = loss.temperature
    torch.testing.assert_close(
        meta["next_state_value"], best_value - temperature * log_prob, rtol=1e-5, atol=1e-5
    )
    chosen, value = loss.worst_vertex(
        TensorDict({"observation": obs, "action": next_action}, [B]), target=True
    )
    torch.testing.assert_close(chosen, vertices[best], rtol=0, atol=0)
    torch.testing.assert_close(value.squeeze(-1), best_value, rtol=1e-5, atol=1e-5)
    # the TD target: the protagonist's own log-probability; truncation bootstraps, termination does not
    not_terminated = (~data["next", "terminated"]).float().squeeze(-1)
    expected = data["next", "reward"].squeeze(-1) + 0.9 * not_terminated * (
        best_value - temperature * log_prob
    )
    torch.testing.assert_close(meta["target_value"], expected, rtol=1e-5, atol=1e-5)
    # the test tells the critics apart: Q1' alone picks another vertex somewhere
    assert (q[0].argmin(-1) != best).any() or (q[1].argmin(-1) != best).any()


def test_actor_loss_vertex_and_gradient_are_the_enumerations():
    """Danskin at the sampled action: the gradient is autograd through the min over (vertex, critic)."""
    actor, critic, _ = nets(2)
    alpha = 0.4
    loss = robust("exhaustive", actor, critic, None, alpha, alpha_init=0.3)
    data = batch(4, alpha=alpha)
    torch.manual_seed(8)
    loss_actor, meta = loss.loss_actor(data)
    loss_actor.backward()
    ours = [p.grad.clone() for p in actor.parameters()]
    actor.zero_grad(set_to_none=True)

    torch.manual_seed(8)  # the same sample a ~ π(·|s)
    obs = data["observation"]
    action, log_prob = compute_rsample_log_prob(actor.get_dist(TensorDict({"observation": obs}, [B])))
    q, vertices = twin_values(critic, loss.qvalue_network_params.detach(), obs, action, alpha)  # (2, B, 8)
    worst = q.permute(1, 0, 2).reshape(B, -1).min(-1)  # over the finite set V x {Q1, Q2}
    by_hand = (loss.temperature * log_prob - worst.values).mean()
    torch.testing.assert_close(loss_actor, by_hand, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(meta["state_action_value_actor"], worst.values.detach(), rtol=1e-5, atol=1e-5)
    by_hand.backward()
    for g, expected in zip(ours, (p.grad for p in actor.parameters()), strict=True):
        torch.testing.assert_close(g, expected, rtol=1e-4, atol=1e-6)
    # the vertex the loss used is that enumeration's, and the twins' minimum, not Q1's, picks it
    best = q.detach().min(0).values.argmin(-1)
    chosen, _ = loss.worst_vertex(TensorDict({"observation": obs, "action": action.detach()}, [B]))
    torch.testing.assert_close(chosen, vertices[best], rtol=0, atol=0)
    assert (q.detach()[0].argmin(-1) != best).any()


def test_collection_search_reads_the_live_twins():
    actor, critic, _ = nets(3)
    alpha = 0.5
    loss = robust("exhaustive", actor, critic, None, alpha)
    loss.make_value_estimator(gamma=0.99)
    search = loss.collection_adversary
    assert isinstance(search, VertexAdversaryModule) and search is not loss.vertex_adversary
    optimiser = torch.optim.Adam(loss.qvalue_network_params.parameters(), lr=0.05)
    for seed in range(3):  # the trained twins, not the initial ones
        optimiser.zero_grad()
        loss.loss_value(batch(seed, alpha=alpha))[0].backward()
        optimiser.step()
    td = TensorDict({"observation": torch.randn(B, N_OBS), "action": SPEC.rand((B,))}, [B])
    with torch.no_grad():
        q, vertices = twin_values(
            critic, loss.qvalue_network_params.data, td["observation"], td["action"], alpha
        )
    torch.testing.assert_close(search(td.clone())["adversary_action"], vertices[q.min(0).values.argmin(-1)])
    # Q2 moves the search: it is the twins' minimum, read at every call
    before = search(td.clone())["adversary_action"]
    with torch.no_grad():
        loss.qvalue_network_params.data[1].apply_(lambda p: p.add_(torch.randn_like(p)))
    assert not torch.equal(search(td.clone())["adversary_action"], before)


def test_sign_search_and_a_network_adversary_run():
    for kind in ("sign", "network"):
        loss = robust(kind, *nets(4), 0.2)
        loss.make_value_estimator(gamma=0.99)
        out = loss(batch(5, alpha=0.2))
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        assert all(torch.isfinite(v).all() for v in out.values()), kind


def test_critics_train_on_the_executed_action():
    actor, critic, adversary = nets(6)
    loss = robust("network", actor, critic, adversary, 0.25)
    loss.make_value_estimator(gamma=0.99)
    data = batch(7, alpha=0.25)
    ran = data["next", "executed_action"]
    params = loss.qvalue_network_params.data
    expected = torch.stack([q_of(critic, params[i], data["observation"], ran) for i in range(2)])
    torch.manual_seed(0)
    torch.testing.assert_close(loss.loss_value(data)[1]["pred_value"], expected, rtol=1e-5, atol=1e-5)
    del data["next", "executed_action"]  # without it: the stored mix, at the loss's α
    torch.testing.assert_close(loss.loss_value(data)[1]["pred_value"], expected, rtol=1e-5, atol=1e-5)
    with pytest.raises(KeyError, match=r"RobustSACLoss\(alpha=0.25\) found neither"):
        loss.loss_value(batch(7, adversary=False, executed=False))


# ---------------------------------------------------------------------- gradients


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_gradients_reach_only_the_right_networks(kind):
    actor, critic, adversary = nets()
    loss = robust(kind, actor, critic, adversary, 0.2)
    loss.make_value_estimator(gamma=0.99)
    critics = list(loss.qvalue_network_params.parameters())
    groups = {
        "actor": list(actor.parameters()),
        "critics": critics,
        "module": list(critic.parameters()),  # tied to Q1, never optimised itself
        "adversary": list(adversary.parameters()),
        "temperature": [loss.log_alpha],
    }
    everything = [p for ps in groups.values() for p in ps]

    def moved_groups(backward):
        for p in everything:
            p.grad = None
        backward()
        return {name for name, ps in groups.items() if moved(ps)}

    assert moved_groups(lambda: loss.loss_actor(batch())[0].backward()) == {"actor"}
    assert moved_groups(lambda: loss.loss_value(batch())[0].backward()) == {"critics"}
    for p in loss.qvalue_network_params.parameters():  # both critics, each on its own
        assert all(p.grad[i].abs().sum() > 0 for i in range(2))
    log_prob = loss.loss_actor(batch())[1]["log_prob"]
    assert moved_groups(lambda: loss.loss_temperature(log_prob).backward()) == {"temperature"}
    if kind == "network":
        adversary_loss = ARSACAdversaryLoss(loss, adversary)
        assert moved_groups(lambda: adversary_loss(batch())["loss_adversary"].backward()) == {"adversary"}


def test_adversary_loss_is_the_twins_minimum_at_a_protagonist_sample():
    actor, critic, adversary = nets(4)
    loss = robust("network", actor, critic, adversary, 0.3)
    adversary_loss = ARSACAdversaryLoss(loss, adversary)
    assert adversary_loss.alpha_schedule is loss.alpha_schedule
    data = batch(6)
    torch.manual_seed(3)
    out = adversary_loss(data)
    torch.manual_seed(3)
    obs = data["observation"]
    with torch.no_grad():
        action = actor.get_dist(TensorDict({"observation": obs}, [B])).rsample()
        mixed = mix_actions(action, adversary(TensorDict({"observation": obs}, [B]))["adversary_action"], 0.3)
        params = loss.qvalue_network_params.data
        q = torch.stack([q_of(critic, params[i], obs, mixed) for i in range(2)]).min(0).values
    torch.testing.assert_close(out["loss_adversary"], q.mean(), rtol=1e-5, atol=1e-5)
    with pytest.raises(TypeError, match="RobustSACLoss it plays against"):
        ARSACAdversaryLoss(actor, adversary)
    # another network than the one the SAC loss holds would train an adversary no TD target uses
    with pytest.raises(ValueError, match="not the adversary network"):
        ARSACAdversaryLoss(loss, deepcopy(adversary))
    with pytest.raises(ValueError, match="not the adversary network"):
        ARSACAdversaryLoss(robust("exhaustive", actor, deepcopy(critic), None, 0.3), adversary)


@pytest.mark.parametrize("family", ["td3", "sac"])
def test_a_critic_module_ties_to_one_live_loss(family):
    """A second loss tying the same critic module would leave the first's module (its attack,
    calibration and checkpoints) reading the second's Q1: refused by name before it touches anything,
    unless untied; a deepcopy (even of a loss that has run) reads its own Q1, a shallow copy shares the
    first's, and a freed loss lets its module tie again."""
    import copy as copying

    from torchrl_robust import RobustTD3Loss

    sac_actor, critic, _ = nets()
    vertex = VertexAdversaryModule(critic, SPEC, 0.2)
    if family == "sac":
        build = partial(RobustSACLoss, sac_actor, action_spec=SPEC)
    else:
        td3_actor = make_actor(SPEC, NET)
        td3_actor(TensorDict({"observation": torch.zeros(1, N_OBS)}, [1]))  # materialise the lazy layers
        build = partial(RobustTD3Loss, td3_actor, action_spec=SPEC)

    def tied_to(loss, module=critic) -> bool:
        q1 = loss.qvalue_network_params.data[0]
        return next(module.parameters()).data_ptr() == next(iter(q1.values(True, True))).data_ptr()

    first = build(critic, adversary=vertex, alpha=0.2)
    first.make_value_estimator(gamma=0.99)
    assert tied_to(first)
    with pytest.raises(ValueError, match=rf"already tied to another {type(first).__name__}'s Q1.*deepcopy"):
        build(critic, adversary=vertex, alpha=0.5)
    # the refusal left the tie and the shared vertex module's α alone
    assert tied_to(first) and first.alpha == vertex.alpha == 0.2
    untied = build(critic, tie_qvalue_network=False)  # its own twins; the module stays the first's
    assert tied_to(first) and not tied_to(untied)
    assert copying.copy(first).qvalue_network is critic and tied_to(first)  # a shallow copy shares it
    # a deepcopy of a loss that has run: its module is its own Q1, and no cached detached copy of the
    # original's critics survives (a change of the copy's Q1 shows in its actor loss)
    first.loss_actor(batch())
    twin = deepcopy(first)
    assert tied_to(twin, twin.qvalue_network) and tied_to(first)
    data = batch(4)
    torch.manual_seed(0)
    before = twin.loss_actor(data)[0]
    with torch.no_grad():
        twin.qvalue_network_params.data[0].apply_(lambda t: t.mul_(2.0))
    fresh = deepcopy(twin)  # copied after the change: caches nothing of the old values
    torch.manual_seed(0)
    changed = twin.loss_actor(data)[0]
    torch.manual_seed(0)
    assert not torch.equal(changed, before) and torch.equal(changed, fresh.loss_actor(data)[0])
    del first, twin, fresh, untied
    assert tied_to(build(critic))  # the first loss is gone: its module may tie again


def test_network_adversary_reads_target_copies_in_the_td_target_and_live_ones_elsewhere():
    """AR-SAC with every target copy apart from its live one: each piece reads the copy it should.

    TD target: the target adversary and the target twins; actor loss: the live adversary and the
    live twins; adversary loss: the live twins. (A fresh loss has target == live, so a swap of the
    two copies in any of the three would pass the tests above.)
    """
    actor, critic, adversary = nets(7)
    alpha, gamma = 0.35, 0.9
    loss = robust("network", actor, critic, adversary, alpha, alpha_init=0.6)
    loss.make_value_estimator(gamma=gamma)
    adversary_loss = ARSACAdversaryLoss(loss, adversary)
    with torch.no_grad():
        loss.target_qvalue_network_params.apply_(lambda p: p + 0.5 * torch.randn_like(p))
        loss.target_adversary_network_params.apply_(lambda p: p + 2.0 * torch.randn_like(p))
    temperature = loss.temperature
    data = batch(8, alpha=alpha)
    obs, next_obs = data["observation"], data["next", "observation"]

    def adversary_at(params, observation):
        with torch.no_grad(), params.to_module(adversary):
            return adversary(TensorDict({"observation": observation}, [B]))["adversary_action"]

    def twin_min(params, observation, action):
        return torch.stack([q_of(critic, params[i], observation, action) for i in range(2)]).min(0).values

    live_q, target_q = loss.qvalue_network_params.detach(), loss.target_qvalue_network_params
    live_adv, target_adv = loss.adversary_network_params.detach(), loss.target_adversary_network_params
    assert not torch.allclose(adversary_at(live_adv, next_obs), adversary_at(target_adv, next_obs))

    # TD target: r + γ(1 - terminated)(min_i Q_i'(s', mix(a', ā'_target(s'))) - τ·log π(a'|s'))
    torch.manual_seed(21)
    _, meta = loss.loss_value(data)
    torch.manual_seed(21)
    with torch.no_grad():
        next_action, next_log_prob = compute_rsample_log_prob(
            actor.get_dist(TensorDict({"observation": next_obs}, [B]))
        )
        mixed = mix_actions(next_action, adversary_at(target_adv, next_obs), alpha)
        next_value = twin_min(target_q, next_obs, mixed) - temperature * next_log_prob
    torch.testing.assert_close(meta["next_state_value"], next_value, rtol=1e-5, atol=1e-5)
    not_terminated = (~data["next", "terminated"]).float().squeeze(-1)
    expected = data["next", "reward"].squeeze(-1) + gamma * not_terminated * next_value
    torch.testing.assert_close(meta["target_value"], expected, rtol=1e-5, atol=1e-5)

    # actor loss: τ·log π(a|s) - min_i Q_i(s, mix(a, ā_live(s))), value and gradient
    torch.manual_seed(22)
    loss_actor, _ = loss.loss_actor(data)
    loss_actor.backward()
    ours = [p.grad.clone() for p in actor.parameters()]
    actor.zero_grad(set_to_none=True)
    torch.manual_seed(22)
    action, log_prob = compute_rsample_log_prob(actor.get_dist(TensorDict({"observation": obs}, [B])))
    by_hand = (
        temperature * log_prob
        - twin_min(live_q, obs, mix_actions(action, adversary_at(live_adv, obs), alpha))
    ).mean()
    torch.testing.assert_close(loss_actor, by_hand, rtol=1e-5, atol=1e-5)
    by_hand.backward()
    for g, want in zip(ours, (p.grad for p in actor.parameters()), strict=True):
        torch.testing.assert_close(g, want, rtol=1e-4, atol=1e-6)
    actor.zero_grad(set_to_none=True)

    # adversary loss: the live twins at the mix of a protagonist sample with ā_live(s)
    torch.manual_seed(23)
    out = adversary_loss(data)
    torch.manual_seed(23)
    with torch.no_grad():
        action = actor.get_dist(TensorDict({"observation": obs}, [B])).rsample()
        q = twin_min(live_q, obs, mix_actions(action, adversary_at(live_adv, obs), alpha))
    torch.testing.assert_close(out["loss_adversary"], q.mean(), rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------------- TorchRL's loss contract


def test_errors():
    actor, critic, adversary = nets()
    with pytest.raises(ValueError, match="got no adversary"):
        RobustSACLoss(actor, critic, alpha=0.1)
    with pytest.raises(ValueError, match="same critic object"):
        RobustSACLoss(actor, critic, adversary=VertexAdversaryModule(make_critic(NET), SPEC, 0.1))
    with pytest.raises(ValueError, match="pass value_network=None"):
        RobustSACLoss(actor, critic, deepcopy(critic))
    with pytest.raises(TypeError, match="not a list"):
        RobustSACLoss(actor, [critic, deepcopy(critic)])
    # a deterministic policy (the DDPG/TD3 actor) has no distribution: named, not an IndexError in SACLoss
    with pytest.raises(TypeError, match=r"stochastic actor_network.*make_stochastic_actor"):
        RobustSACLoss(make_actor(SPEC, NET), critic, action_spec=SPEC)
    loss = robust("exhaustive", actor, critic, adversary, 0.2)
    with pytest.raises(ValueError, match=r"executed_action='executed_action' is the root key"):
        loss.set_keys(executed_action="executed_action")


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_tensordict_keys_and_in_keys(kind):
    loss = robust(kind, *nets(), 0.2)
    defaults = {
        "action": "action",
        "adversary_action": "adversary_action",
        "executed_action": ("next", "executed_action"),
        "state_action_value": "state_action_value",
        "priority": "td_error",
        "reward": "reward",
        "done": "done",
        "terminated": "terminated",
    }
    for key, value in defaults.items():
        assert getattr(loss.tensor_keys, key) == value, key
    assert {"adversary_action", ("next", "executed_action"), "action", ("next", "observation")} <= set(
        loss.in_keys
    )
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        deepcopy(loss).set_keys(unknown_key="x")
    renamed = deepcopy(loss)
    renamed.set_keys(adversary_action="adv", executed_action=("next", "ran"), reward="r")
    assert {"adv", ("next", "ran"), ("next", "r")} <= set(renamed.in_keys)
    assert not {"adversary_action", ("next", "executed_action")} & set(renamed.in_keys)
    renamed.make_value_estimator(ValueEstimators.TD0)
    assert renamed.value_estimator.tensor_keys.reward == "r"


@pytest.mark.parametrize("kind", ["exhaustive", "sign", "network"])
def test_keyword_call_and_selected_in_keys_match_the_tensordict_call(kind):
    loss = robust(kind, *nets(), 0.3)
    loss.make_value_estimator(gamma=0.99)
    data = batch(2, alpha=0.3)
    torch.manual_seed(0)
    by_td = loss(data.clone())
    torch.manual_seed(0)
    selected = loss(data.select(*loss.in_keys, strict=False))
    torch.manual_seed(0)
    by_kwargs = loss(**dict(data.select(*loss.in_keys, strict=False).flatten_keys("_").items()))
    assert len(by_kwargs) == len(loss.out_keys)
    for key, value in zip(loss.out_keys, by_kwargs, strict=True):
        torch.testing.assert_close(value, by_td[key], msg=key)
        torch.testing.assert_close(selected[key], by_td[key], msg=key)


@pytest.mark.parametrize("reduction", [None, "mean", "sum", "none"])
def test_reduction(reduction):
    loss = robust("exhaustive", *nets(), 0.2, reduction=reduction, scalar_output_mode="exclude")
    loss.make_value_estimator(gamma=0.99)
    out = loss(batch())
    for key in ("loss_actor", "loss_qvalue", "loss_alpha"):
        assert out[key].shape == (torch.Size([B]) if reduction == "none" else torch.Size([])), key


def test_state_dict_round_trip_and_reset():
    loss, other = robust("network", *nets(0), 0.2), robust("network", *nets(1), 0.2)
    for each in (loss, other):
        each.make_value_estimator(gamma=0.99)
    data = batch()
    torch.manual_seed(0)
    first = loss(data.clone())
    other.load_state_dict(loss.state_dict())
    torch.manual_seed(0)
    second = other(data.clone())
    for key in first.keys():
        torch.testing.assert_close(first[key], second[key], msg=key)
    names = [n for n in loss._modules if n.endswith("_params")]
    assert {"target_qvalue_network_params", "target_adversary_network_params"} <= set(names)
    with torch.no_grad():
        for name in names:
            getattr(loss, name).apply_(lambda t: t.add_(1000))
    shifted = {name: getattr(loss, name).clone() for name in names}
    loss.reset_parameters_recursive()
    assert all((getattr(loss, name) != shifted[name]).any() for name in names)


def test_moves_reach_the_bounds_and_keep_the_tie():
    actor, critic, _ = nets(5)
    loss = robust("exhaustive", actor, critic, None, 0.3)
    loss.make_value_estimator(gamma=0.99)
    keys = set(loss.state_dict())
    loss.double()
    assert set(loss.state_dict()) == keys  # the searches' bounds are not loss state
    for search in (loss.vertex_adversary, loss.collection_adversary, loss._target_vertex_search):
        assert search.low.dtype == search.high.dtype == torch.float64
    assert (
        critic.module[0].weight.data_ptr() == loss.qvalue_network_params["module", "0", "weight"].data_ptr()
    )
    out = loss(batch().apply(lambda x: x.double() if x.is_floating_point() else x))
    assert out["loss_qvalue"].dtype == torch.float64 and torch.isfinite(out["loss_qvalue"])
    # the meta device: the module's own tensors stay behind in a move, and `.data =` cannot change their
    # type, so the tie gives the module new parameters on Q1's storage
    loss.to("meta")
    assert {p.device.type for p in critic.parameters()} == {"meta"}
    assert loss.collection_adversary.low.device.type == "meta"


def test_temperature_is_per_seed_on_a_stacked_critic():
    members = [nets(s) for s in (0, 1, 2)]
    actor = stack_modules([m[0] for m in members])
    critic = stack_modules([m[1] for m in members])
    loss = RobustSACLoss(actor, critic, adversary=VertexAdversaryModule(critic, SPEC, 0.2), action_spec=SPEC)
    loss.make_value_estimator(gamma=0.99)
    loss.reduction = "none"
    assert loss.log_alpha.shape == (3,) and loss.seed_state_keys == ("log_alpha",)
    with torch.no_grad():
        loss.log_alpha.copy_(torch.tensor([0.0, -1.0, 1.0]))
    data = torch.stack([batch(s) for s in range(3)])
    loss_actor, meta = loss.loss_actor(data)
    assert loss_actor.shape == meta["log_prob"].shape == (3, B)
    temperature_loss = loss.loss_temperature(meta["log_prob"])
    expected = -loss.log_alpha.detach().unsqueeze(-1) * (meta["log_prob"] + loss.target_entropy)
    torch.testing.assert_close(temperature_loss.detach(), expected)
    assert loss.loss_value(data)[0].shape == (3, B)


# ---------------------------------------------------------------------- algorithms and trainer


def test_algorithms_labels_and_config():
    assert (SAC().label, EARSAC().label, ARSAC().label) == ("SAC", "EAR-SAC", "AR-SAC (1:1)")
    assert (
        label_of({"algo": "ar_sac", "update_ratio": 10, "schedule": "alternate"})
        == "AR-SAC (10:1, alternate)"
    )
    assert not SAC.additive_exploration and SAC.learned_adversary is False and ARSAC.learned_adversary
    for algo, extra in (("sac", []), ("ar_sac", ["algo.update_ratio=10"]), ("ear_sac", ["algo.search=auto"])):
        cfg = compose_config(["env=Humanoid-v4", f"algo={algo}", *extra])
        validate_config(cfg)
        assert (cfg.algo.temperature_init, cfg.algo.learn_temperature, cfg.algo.target_entropy) == (
            1.0,
            True,
            None,
        )
    for override, match in (
        ("algo.temperature_lr=0", "temperature_lr=0"),
        ("algo.scale_lb=-1", "scale_lb=-1"),
    ):
        with pytest.raises(ValueError, match=match):
            validate_config(compose_config([*TINY, "algo=sac", override]))
    with pytest.raises(Exception, match="policy_delay"):
        compose_config(["algo=sac", "algo.policy_delay=2"])


@pytest.mark.parametrize("algo", ["sac", "ar_sac", "ear_sac"])
def test_trainer_reads_the_trained_critics(tmp_path, algo):
    cfg = compose_config([*TINY, f"algo={algo}", "alpha=0.2", "exploration.target=protagonist"])
    trainer = Trainer(cfg, tmp_path / "a")
    loss, agent = trainer.loss, trainer.agent
    # exploration is the policy's own sampling: no noise module, no noise on the mixed action
    policy = make_exploration_policy(cfg, agent, trainer.algorithm)
    assert list(policy.module) == [m for m in (agent.actor, agent.adversary) if m is not None]
    # ... and with the noise on the mix (the default target), the env adds none (DDPG's: exploration.sigma)
    mixed = compose_config([*TINY, f"algo={algo}", "alpha=0.2", "exploration.target=mixed"])
    assert mixed.exploration.sigma > 0 and Trainer(mixed, tmp_path / "m").env.transform[-1].noise_std == 0.0
    # the optimisers step the loss's twins and the temperature
    stepped = {id(p) for g in trainer.optimisers["critic"].param_groups for p in g["params"]}
    assert stepped == {id(p) for p in loss.qvalue_network_params.parameters()}
    assert trainer.optimisers["temperature"].param_groups[0]["params"] == [loss.log_alpha]
    trainer.buffer.extend(trainer.env.rollout(48, break_when_any_done=False).reshape(-1))
    temperature = loss.temperature.clone()
    for _ in range(3):
        before = loss.temperature.clone()
        out = trainer.update(trainer.buffer.sample())
    assert {"loss_value", "loss_actor", "loss_temperature", "temperature", "entropy"} <= set(out)
    assert not torch.equal(loss.temperature, temperature)
    # the logged temperature is the one the update's actor loss used (before the step), and the
    # entropy the actor sample's -log pi: a TanhNormal's log-density is finite, not the loss's sign
    assert torch.equal(out["temperature"], before) and not torch.equal(out["temperature"], loss.temperature)
    assert out["entropy"].shape == () and torch.isfinite(out["entropy"])
    s = trainer.state
    assert (s.critic_updates, s.actor_updates, s.adversary_updates) == (3, 3, 3 if algo == "ar_sac" else 0)
    # the critic module (evaluation attack, calibration, checkpoints) is the trained Q1
    q1 = loss.qvalue_network_params.data[0]
    for key, value in TensorDict.from_module(agent.critic).items(True, True):
        assert torch.equal(value, q1.get(key)), key
    assert agent.attack.critic is agent.critic
    state = trainer.state_dict()
    for key, value in state["critic"].items():
        assert torch.equal(value, q1.get(tuple(key.split(".")))), key
    # the collector's adversary is the loss's (EAR-SAC: the search on the live twins), not a copy
    assert agent.adversary is loss.collection_adversary
    collector = trainer.make_collector()
    try:
        assert collector.policy.module[-1] is (agent.adversary or agent.actor)
    finally:
        collector.shutdown()
    # a round trip keeps the tie and the temperature
    again = Trainer(cfg, tmp_path / "b")
    again.load_state_dict(state)
    assert torch.equal(again.loss.log_alpha, loss.log_alpha)
    critic, q1 = TensorDict.from_module(again.agent.critic), again.loss.qvalue_network_params.data[0]
    assert all(torch.equal(critic.get(k), q1.get(k)) for k in critic.keys(True, True))
    # the same storage, not equal values only: the next optimiser step shows through to the module
    assert all(critic.get(k).data_ptr() == q1.get(k).data_ptr() for k in critic.keys(True, True))


@pytest.mark.parametrize(("ratio", "schedule"), [(3, "extra"), (3, "alternate"), (1, "alternate")])
def test_ar_sac_trainer_steps_its_players_by_the_schedule(tmp_path, ratio, schedule):
    """AR-SAC at K:1: the trainer's updates step the protagonist and the adversary network as
    ``UpdateSchedule`` says (extra: an adversary step on top of every K-th; alternate: K, then 1), and an
    adversary step moves the adversary network only when it is that player's turn."""
    overrides = [*TINY, "algo=ar_sac", "alpha=0.2", f"algo.update_ratio={ratio}", f"algo.schedule={schedule}"]
    trainer = Trainer(compose_config(overrides), tmp_path)
    trainer.buffer.extend(trainer.env.rollout(48, break_when_any_done=False).reshape(-1))
    schedule_of = trainer.algorithm.update_schedule()
    adversary = trainer.agent.adversary
    steps = 2 * (ratio + 1)
    for t in range(steps):
        before = [p.detach().clone() for p in adversary.parameters()]
        trainer.update(trainer.buffer.sample())
        moved_now = any(not torch.equal(b, p) for b, p in zip(before, adversary.parameters(), strict=True))
        assert moved_now == schedule_of.players(t)[1], t
    expected = [sum(schedule_of.players(t)[i] for t in range(steps)) for i in (0, 1)]
    s = trainer.state
    assert (s.critic_updates, s.actor_updates, s.adversary_updates) == (steps, *expected)
    assert expected[1] == (-(-steps // ratio) if schedule == "extra" else steps // (ratio + 1))  # K:1


def test_stacked_update_equals_single_updates(tmp_path, monkeypatch, generator):
    """S single draws of (B, N) are not one draw of (S, B, N): the same ε for every seed here."""
    import test_seed_stack as stack_tests

    def same_noise_per_seed(shape, dtype=None, device=None):
        base = torch.linspace(-1.5, 1.5, shape[-2] * shape[-1], dtype=dtype, device=device)
        return base.reshape(shape[-2:]).expand(shape).clone()

    monkeypatch.setattr("torch.distributions.normal._standard_normal", same_noise_per_seed)
    for algo in ("sac", "ar_sac", "ear_sac"):
        cfg = stack_tests._cfg(algo, seeds=(3, 5))
        stack = SeedStackTrainer(cfg, tmp_path / algo / "job")
        singles = [Trainer(seed_config(cfg, s), tmp_path / algo / f"single-{s}") for s in stack.seeds]
        for i, single in enumerate(singles):
            stack_tests._assert_close(
                stack_tests._stacked_state(stack, i), stack_tests._single_state(single), 0
            )
        obs_dim = stack.env.observation_spec["observation"].shape[-1]
        for _ in range(3):
            sample = stack_tests._batch(2, 16, obs_dim, stack.agent.spec.shape[-1], generator)
            out = stack.update(sample.clone())
            for i, single in enumerate(singles):
                for key, value in single.update(sample[i].clone()).items():
                    assert torch.allclose(out[key][i], value, atol=1e-5, rtol=0), (algo, key)
        for i, single in enumerate(singles):
            stack_tests._assert_close(
                stack_tests._stacked_state(stack, i), stack_tests._single_state(single), 1e-5
            )
            cut = stack.seed_state_dict(i)
            assert cut["loss"]["log_alpha"].shape == ()  # a single run's temperature
            single_moments = single.optimisers["temperature"].state_dict()["state"][0]
            for key, value in cut["optimisers"]["temperature"]["state"][0].items():
                assert torch.allclose(torch.as_tensor(value), torch.as_tensor(single_moments[key]), atol=1e-6)


HOPPER = [*tiny_run(frames=300, random_frames=150, batch=32), "logger=none", "env.max_episode_steps=60"]
DOCUMENTED_METRICS = set(
    re.findall(
        r"`((?:train|eval|time)/\w+)`", (Path(__file__).parents[1] / "docs/guide/commands.md").read_text()
    )
)


@pytest.mark.parametrize(("algo", "adversary_updates"), [("sac", 0), ("ar_sac", 150), ("ear_sac", 0)])
def test_real_short_hopper_run(tmp_path, algo, adversary_updates):
    cfg = compose_config([*HOPPER, f"algo={algo}", "alpha=0.1", "logger=csv"])
    result = train(cfg, tmp_path)
    # every metric the run logs is in the guide's list, and the SAC family's own are logged
    with open(tmp_path / "metrics.csv") as f:
        written = {row["key"] for row in csv.DictReader(f)}
    assert written <= DOCUMENTED_METRICS, written - DOCUMENTED_METRICS
    assert {"train/loss_temperature", "train/temperature", "train/entropy", "eval/q_bias_ratio"} <= written
    assert result["status"] == "complete" and result["algo"] == algo
    assert result["updates"] == {"critic": 150, "actor": 150, "adversary": adversary_updates}
    assert (
        result["final_eval_return"] is not None and result["final_eval_return_vertex_adversary"] is not None
    )
    assert result["final_q_bias_ratio"] is not None and result["attack_search"] == "exhaustive"
    assert json.loads((tmp_path / "result.json").read_text())["search"] == (
        "exhaustive" if algo == "ear_sac" else None
    )
    # the run folder rebuilds as any other: the stochastic actor, the trained Q1
    _, _, agent = load_run(tmp_path)
    assert type(agent.actor).__name__ == "ProbabilisticActor" and agent.complete
    twins = CheckpointManager(tmp_path / "checkpoints").load()[0]["loss"]  # the loss's stacked twins
    rebuilt = agent.critic.state_dict()
    assert rebuilt and all(torch.equal(v, twins[f"qvalue_network_params.{k}"][0]) for k, v in rebuilt.items())


def test_seed_stacked_short_hopper_run(tmp_path):
    cfg = compose_config([*HOPPER, "algo=ear_sac", "alpha=0.1", "seeds=[0,1]", "train.checkpoint_every=300"])
    results = train_seeds(cfg, tmp_path / "job")
    assert [r["seed"] for r in results] == [0, 1] and all(r["status"] == "complete" for r in results)
    assert results[0]["final_eval_return"] != results[1]["final_eval_return"]
    for seed in (0, 1):
        run = seed_run_dir(tmp_path / "job", seed)
        _, _, agent = load_run(run)
        assert agent.frames == 300 and agent.complete
