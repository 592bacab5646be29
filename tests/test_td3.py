"""The TD3 family: RobustTD3Loss, ARTD3AdversaryLoss and the td3 / ar_td3 / ear_td3 algorithms."""

import inspect
import itertools
import json
from copy import deepcopy

import pytest
import torch
from conftest import make_actor, make_critic
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import SoftUpdate, TD3Loss

from torchrl_robust import (
    ARDDPGAdversaryLoss,
    ARTD3AdversaryLoss,
    RobustTD3Loss,
    VertexAdversaryModule,
    mix_actions,
)
from torchrl_robust.algorithms import ARTD3, EARTD3, TD3, DelayedUpdateSchedule, UpdateSchedule, label_of
from torchrl_robust.algorithms.base import critics_in_a_loop
from torchrl_robust.config import ARTD3Config, TD3Config, compose_config, validate_config
from torchrl_robust.trainers.trainer import Trainer, train

N_OBS, N_ACT, B = 5, 3, 24
# asymmetric, non-unit box: the vertices, the clamp and the noise scaling all read it
SPEC = Bounded(low=torch.tensor([-1.0, 0.0, -0.4]), high=torch.tensor([1.0, 2.0, 0.4]))
TINY = [
    "env=Pendulum-v1",
    "logger=none",
    "network.actor_cells=[8]",
    "network.critic_cells=[8]",
    "optim.batch_size=16",
]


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
        td["adversary_action"] = adv
    if executed:
        td["next", "executed_action"] = mix_actions(action, adv, alpha)
    return td


def nets(seed=0):
    torch.manual_seed(seed)
    actor, critic = make_actor(N_OBS, SPEC), make_critic(N_OBS, N_ACT)
    adversary = make_actor(N_OBS, SPEC, out_key="adversary_action")
    return actor, critic, adversary


def ear_loss(actor, critic, alpha=0.3, **kwargs):
    return RobustTD3Loss(actor, critic, adversary=VertexAdversaryModule(critic, SPEC, alpha), **kwargs)


def grads(params):
    return [p.grad for p in params]


def moved(params) -> bool:
    return any(g is not None and g.abs().sum() > 0 for g in grads(params))


def q_of(critic, params, obs, action):
    """One critic, by hand: ``params`` loaded into the module, a plain (non-vmapped) call."""
    with params.to_module(critic):
        td = TensorDict({"observation": obs, "action": action}, obs.shape[:-1])
        return critic(td)["state_action_value"]


def all_vertices():
    return torch.tensor(list(itertools.product(*zip(SPEC.space.low.tolist(), SPEC.space.high.tolist()))))


# ---------------------------------------------------------------------- α = 0 is TD3


@pytest.mark.parametrize("deactivate_vmap", [False, True], ids=["vmap", "loop"])
def test_alpha_zero_without_adversary_is_td3loss_exactly(deactivate_vmap):
    """Every output and gradient to the bit, with the critics in one vmap call or in a loop (the actor loss
    then runs Q2 without a graph: the gradient may not change)."""
    actor, critic, _ = nets()
    kwargs = {"action_spec": SPEC, "loss_function": "l2", "policy_noise": 0.3, "noise_clip": 0.4,
              "deactivate_vmap": deactivate_vmap}  # fmt: skip
    ref = TD3Loss(actor, critic, **kwargs)
    ours = RobustTD3Loss(actor, critic, adversary=None, alpha=0.0, **kwargs)
    ours.load_state_dict(ref.state_dict())  # the same twin critics and targets
    with torch.no_grad():  # targets that differ from the live networks, so a swap would show
        for loss in (ref, ours):
            loss.target_qvalue_network_params.mul_(0.9)
            loss.target_actor_network_params.mul_(1.1)
    outputs, gradients = [], []
    for loss in (ours, ref):
        loss.make_value_estimator(gamma=0.97)
        data = batch(3, adversary=False, executed=False)
        torch.manual_seed(11)  # the same smoothing-noise draw
        out = loss(data)
        (out["loss_actor"] + out["loss_qvalue"]).backward()
        outputs.append((out, data["td_error"]))
        params = [*loss.actor_network_params.values(True, True)]
        params += list(loss.qvalue_network_params.values(True, True))
        gradients.append([p.grad.clone() for p in params])
        actor.zero_grad(set_to_none=True)
    (a, a_priority), (b, b_priority) = outputs
    assert set(a.keys()) == set(b.keys())
    for key in b.keys():
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)
    torch.testing.assert_close(a_priority, b_priority, rtol=0, atol=0)
    for ga, gb in zip(*gradients, strict=True):
        torch.testing.assert_close(ga, gb, rtol=0, atol=0)
    # and the loss pieces the trainer calls are the same numbers
    torch.manual_seed(11)
    loss_value, meta = ours.loss_value(batch(3, adversary=False, executed=False))
    torch.testing.assert_close(loss_value, b["loss_qvalue"], rtol=0, atol=0)
    assert meta["pred_value"].shape == (2, B)


@pytest.mark.parametrize("adversary", ["none", "network", "vertex"])
@pytest.mark.parametrize("deactivate_vmap", [False, True], ids=["vmap", "loop"])
def test_actor_loss_without_the_other_critics_is_the_same_to_the_bit(adversary, deactivate_vmap):
    """``actor_values_of_all_critics=False`` (the trainers' setting) leaves Q2 out of the actor step: the
    loss and every gradient are those of the default, which runs every critic as TD3Loss does; only the
    metadata shrinks to Q1's row."""
    values, gradients, metas = [], [], []
    for every in (True, False):
        actor, critic, adv_net = nets()
        adv = {"none": None, "network": adv_net, "vertex": VertexAdversaryModule(critic, SPEC, 0.3)}[
            adversary
        ]
        loss = RobustTD3Loss(
            actor, critic, adversary=adv, alpha=0.0 if adv is None else 0.3, action_spec=SPEC,
            deactivate_vmap=deactivate_vmap, actor_values_of_all_critics=every,
        )  # fmt: skip
        loss.make_value_estimator(gamma=0.97)
        value, meta = loss.loss_actor(batch(5, adversary=adversary == "network"))
        value.backward()
        params = [
            *loss.actor_network_params.values(True, True),
            *loss.qvalue_network_params.values(True, True),
        ]
        if adversary == "network":
            params += list(loss.adversary_network_params.values(True, True))
        values.append(value)
        gradients.append([p.grad for p in params])
        metas.append(meta["state_action_value_actor"])
    torch.testing.assert_close(values[0], values[1], rtol=0, atol=0)
    for ga, gb in zip(*gradients, strict=True):
        assert (ga is None) == (gb is None)
        if ga is not None:
            torch.testing.assert_close(ga, gb, rtol=0, atol=0)
    assert metas[0].shape == (2, B) and metas[1].shape == (1, B)
    torch.testing.assert_close(metas[1], metas[0][:1], rtol=0, atol=0)
    assert moved(list(loss.actor_network_params.values(True, True)))  # the actor did get a gradient


def test_the_td3_algorithms_actor_step_runs_q1_only_in_a_loop(tmp_path):
    """The trainers log no actor Q, so the algorithm's loss skips Q2 in the actor step."""
    trainer = Trainer(compose_config([*TINY, "algo=td3", "algo.vmap_critics=false"]), tmp_path)
    assert trainer.loss.deactivate_vmap and not trainer.loss.actor_values_of_all_critics
    td = trainer.env.rollout(20, break_when_any_done=False)
    _, meta = trainer.loss.loss_actor(td)
    assert meta["state_action_value_actor"].shape == (1, 20)


def test_loop_critics_read_every_optimiser_and_target_step():
    """In a loop the target and detached critics are module copies bound to the loss's storage (no swap
    per call): three Adam and target steps later they still give TD3Loss's numbers to the bit, a deep
    copy reads its own parameters, and a dtype change rebinds them."""
    kwargs = {"action_spec": SPEC, "loss_function": "l2", "deactivate_vmap": True}
    losses = []
    for cls in (TD3Loss, RobustTD3Loss):
        actor, critic, _ = nets()
        loss = cls(actor, critic, **kwargs) if cls is TD3Loss else cls(actor, critic, alpha=0.0, **kwargs)
        loss.make_value_estimator(gamma=0.97)
        losses.append((loss, torch.optim.Adam(loss.parameters(), lr=1e-2), SoftUpdate(loss, tau=0.3)))
    losses[1][0].load_state_dict(losses[0][0].state_dict())
    for step in range(3):
        outs = []
        for loss, optimiser, target in losses:
            torch.manual_seed(step)
            out = loss(batch(step, adversary=False, executed=False))
            optimiser.zero_grad()
            (out["loss_actor"] + out["loss_qvalue"]).backward()
            optimiser.step()
            target.step()
            outs.append(out)
        for key in ("loss_actor", "loss_qvalue", "next_state_value", "pred_value"):
            torch.testing.assert_close(
                outs[1][key], outs[0][key], rtol=0, atol=0, msg=f"{key} at step {step}"
            )
    ours = losses[1][0]
    data = batch(5, adversary=False, executed=False)

    def values(loss, data=data):
        torch.manual_seed(0)
        return loss.loss_value(data)[1]["next_state_value"], loss.loss_actor(data)[0]

    copy = deepcopy(ours)
    with torch.no_grad():
        copy.target_qvalue_network_params.mul_(0.5)
        copy.qvalue_network_params.mul_(0.5)
    (target, actor), (copy_target, copy_actor) = values(ours), values(copy)
    assert not torch.equal(target, copy_target) and not torch.equal(actor, copy_actor)
    assert all(torch.equal(a, b) for a, b in zip(values(ours), (target, actor), strict=True))
    ours.double()
    doubled = values(ours, data.apply(lambda x: x.double() if x.is_floating_point() else x))
    assert all(v.dtype == torch.float64 for v in doubled)
    # the actor loss (no noise draw, whose double stream differs) reads the same critics, now in float64
    torch.testing.assert_close(doubled[1].float(), actor, rtol=1e-5, atol=1e-5)


def test_noise_draw_follows_the_seed():
    actor, critic, _ = nets()
    loss = RobustTD3Loss(actor, critic, action_spec=SPEC)
    loss.make_value_estimator(gamma=0.99)
    values = []
    for seed in (0, 0, 1):
        torch.manual_seed(seed)
        values.append(loss.loss_value(batch(adversary=False, executed=False))[1]["next_state_value"])
    assert torch.equal(values[0], values[1]) and not torch.equal(values[0], values[2])


def test_accepts_every_td3loss_argument():
    ours = inspect.signature(RobustTD3Loss.__init__).parameters
    theirs = inspect.signature(TD3Loss.__init__).parameters
    assert set(theirs) <= set(ours)
    for name, param in theirs.items():
        assert ours[name].default == param.default, name


def test_critics_train_on_the_executed_action():
    actor, critic, adversary = nets(6)
    loss = RobustTD3Loss(actor, critic, adversary=adversary, alpha=0.25)
    loss.make_value_estimator(gamma=0.99)
    data = batch(7, alpha=0.25)
    ran = data["next", "executed_action"]
    expected = torch.stack(
        [q_of(critic, loss.qvalue_network_params.data[i], data["observation"], ran) for i in range(2)]
    ).squeeze(-1)
    torch.testing.assert_close(loss.loss_value(data)[1]["pred_value"], expected, rtol=1e-5, atol=1e-5)
    # without the recorded key: the mix of the stored actions, at the loss's α
    del data["next", "executed_action"]
    torch.testing.assert_close(loss.loss_value(data)[1]["pred_value"], expected, rtol=1e-5, atol=1e-5)
    # a renamed key is read
    renamed = batch(7, alpha=0.25, executed=False)
    renamed["next", "ran"] = ran
    loss.set_keys(executed_action=("next", "ran"))
    torch.testing.assert_close(loss.loss_value(renamed)[1]["pred_value"], expected, rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------------- vertex search vs brute force


def test_td_target_vertex_is_the_brute_force_argmin_of_min_target_critics():
    actor, critic, _ = nets(1)
    alpha, sigma, clip = 0.3, 0.2, 0.5
    loss = ear_loss(actor, critic, alpha, policy_noise=sigma, noise_clip=clip)
    loss.make_value_estimator(gamma=0.9)
    with torch.no_grad():  # targets apart from the live nets and the two critics apart from each other
        loss.target_qvalue_network_params.apply_(lambda p: p + 0.3 * torch.randn_like(p))
        loss.target_actor_network_params.apply_(lambda p: p * 1.2)
    data = batch(2, alpha=alpha)
    torch.manual_seed(5)
    _, meta = loss.loss_value(data)

    # by hand: the same noise draw, the target actor, all 2^N vertices, both target critics
    torch.manual_seed(5)
    noise = (torch.randn_like(data["action"]) * sigma).clamp(-clip, clip)
    obs = data["next", "observation"]
    with torch.no_grad(), loss.target_actor_network_params.to_module(actor):
        smoothed = (actor(TensorDict({"observation": obs}, [B]))["action"] + noise).clamp(
            SPEC.space.low, SPEC.space.high
        )
        vertices = all_vertices()  # (8, 3)
        mixed = mix_actions(smoothed.unsqueeze(1), vertices, alpha)  # (B, 8, 3)
        obs_v = obs.unsqueeze(1).expand(B, len(vertices), N_OBS)
        q = torch.stack([q_of(critic, loss.target_qvalue_network_params[i], obs_v, mixed) for i in range(2)])
        twin_min = q.min(0).values.squeeze(-1)  # (B, 8)
    best_value, best = twin_min.min(-1)
    torch.testing.assert_close(meta["next_state_value"], best_value, rtol=1e-5, atol=1e-5)
    chosen, value = loss.worst_vertex(TensorDict({"observation": obs, "action": smoothed}, [B]), target=True)
    torch.testing.assert_close(chosen, vertices[best], rtol=0, atol=0)
    torch.testing.assert_close(value.squeeze(-1), best_value, rtol=1e-5, atol=1e-5)
    # the TD target is built on that value (truncation bootstraps, termination does not)
    not_terminated = (~data["next", "terminated"]).float().squeeze(-1)
    expected = data["next", "reward"].squeeze(-1) + 0.9 * not_terminated * best_value
    torch.testing.assert_close(meta["target_value"], expected, rtol=1e-5, atol=1e-5)
    # the test can tell the critics apart: Q1' alone picks another vertex somewhere
    assert (q[0].squeeze(-1).argmin(-1) != best).any() or (q[1].squeeze(-1).argmin(-1) != best).any()


def test_actor_loss_vertex_is_the_brute_force_argmin_of_live_q1():
    actor, critic, _ = nets(2)
    alpha = 0.4
    loss = ear_loss(actor, critic, alpha)
    data = batch(4, alpha=alpha)
    loss_actor, meta = loss.loss_actor(data)

    obs = data["observation"]
    with torch.no_grad():
        action = actor(TensorDict({"observation": obs}, [B]))["action"]
        vertices = all_vertices()
        mixed = mix_actions(action.unsqueeze(1), vertices, alpha)
        obs_v = obs.unsqueeze(1).expand(B, len(vertices), N_OBS)
        q = torch.stack([q_of(critic, loss.qvalue_network_params.data[i], obs_v, mixed) for i in range(2)])
        q = q.squeeze(-1)  # (2, B, 8)
    best = q[0].argmin(-1)
    chosen, _ = loss.worst_vertex(TensorDict({"observation": obs, "action": action}, [B]))
    torch.testing.assert_close(chosen, vertices[best], rtol=0, atol=0)
    q1_at_best = q[0].gather(-1, best.unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(loss_actor, -q1_at_best.mean(), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(meta["state_action_value_actor"][0], q1_at_best, rtol=1e-5, atol=1e-5)
    # Q1, not the twin minimum: the two pick different vertices for some states here
    assert (q.min(0).values.argmin(-1) != best).any()


def test_sign_search_runs_on_the_twin_minimum():
    actor, critic, _ = nets(3)
    critic_sign = VertexAdversaryModule(critic, SPEC, 0.2, search="sign")
    loss = RobustTD3Loss(actor, critic, adversary=critic_sign)
    loss.make_value_estimator(gamma=0.99)
    loss_value, meta = loss.loss_value(batch(5, alpha=0.2))
    loss_value.backward()
    assert torch.isfinite(meta["next_state_value"]).all()
    td = TensorDict({"observation": torch.randn(B, N_OBS), "action": SPEC.rand((B,))}, [B])
    v, _ = loss.worst_vertex(td, target=True)
    assert bool(((v == SPEC.space.low) | (v == SPEC.space.high)).all())


# ---------------------------------------------------------------------- gradients and parameters


def test_gradients_reach_only_the_right_networks():
    for kind in ("vertex", "network"):
        actor, critic, adversary = nets()  # each loss its own critic: a critic module ties to one loss
        loss = (
            ear_loss(actor, critic, 0.2)
            if kind == "vertex"
            else RobustTD3Loss(actor, critic, adversary=adversary, alpha=0.2)
        )
        loss.make_value_estimator(gamma=0.99)
        critics = list(loss.qvalue_network_params.parameters())
        every = [*actor.parameters(), *critics, *critic.parameters(), *adversary.parameters()]

        def reset(every=every):
            for p in every:
                p.grad = None

        loss.loss_actor(batch())[0].backward()
        assert moved(actor.parameters()), kind
        assert not moved(critics) and not moved(critic.parameters()) and not moved(adversary.parameters())
        reset()
        loss.loss_value(batch())[0].backward()
        assert all(p.grad is not None and p.grad[i].abs().sum() > 0 for p in critics for i in range(2)), kind
        assert not moved(actor.parameters()) and not moved(adversary.parameters())
        reset()
        if kind == "network":
            ARTD3AdversaryLoss(loss, adversary)(batch())["loss_adversary"].backward()
            assert moved(adversary.parameters())
            assert not moved(actor.parameters()) and not moved(critics) and not moved(critic.parameters())
            reset()


def test_adversary_loss_reads_q1_from_the_td3_loss():
    """Untied, the critic module keeps its stale parameters: the adversary must follow the loss's Q1."""
    actor, critic, adversary = nets(4)
    loss = RobustTD3Loss(actor, critic, adversary=adversary, alpha=0.3, tie_qvalue_network=False)
    ours = ARTD3AdversaryLoss(loss, adversary)
    stale = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.3)
    data = batch(6)

    def adversary_grad(adversary_loss):
        for p in adversary.parameters():
            p.grad = None
        adversary_loss(data)["loss_adversary"].backward()
        return torch.cat([p.grad.flatten() for p in adversary.parameters()])

    g0, g_stale = adversary_grad(ours), adversary_grad(stale)
    with torch.no_grad():
        loss.qvalue_network_params.data[1].apply_(lambda p: p.mul_(3.0))  # Q2 only: no effect
    torch.testing.assert_close(adversary_grad(ours), g0)
    with torch.no_grad():
        loss.qvalue_network_params.data[0].apply_(lambda p: p.add_(0.5 * torch.randn_like(p)))  # Q1
    g1 = adversary_grad(ours)
    assert not torch.allclose(g1, g0)
    torch.testing.assert_close(adversary_grad(stale), g_stale)  # the trap this loss avoids
    # its value is Q1 of the loss at mix(π(s), ā(s))
    out = ours(data)
    with torch.no_grad():
        td = data.select("observation").clone()
        mixed = mix_actions(actor(td.clone())["action"], adversary(td.clone())["adversary_action"], 0.3)
        q1 = q_of(critic, loss.qvalue_network_params.data[0], data["observation"], mixed)
    torch.testing.assert_close(out["loss_adversary"], q1.mean(), rtol=1e-5, atol=1e-5)
    assert ours.alpha_schedule is loss.alpha_schedule


def test_critic_module_is_tied_to_the_trained_q1():
    actor, critic, _ = nets(5)
    loss = ear_loss(actor, critic, 0.1)
    loss.make_value_estimator(gamma=0.99)
    optimiser = torch.optim.Adam(loss.qvalue_network_params.parameters(), lr=1e-2)
    before = [p.detach().clone() for p in critic.parameters()]
    loss.loss_value(batch())[0].backward()
    optimiser.step()
    module = TensorDict.from_module(critic)
    q1 = loss.qvalue_network_params.data[0]
    for key in module.keys(True, True):
        assert torch.equal(module.get(key), q1.get(key))
    assert any(not torch.equal(p, b) for p, b in zip(critic.parameters(), before, strict=True))
    # a checkpoint round trip copies in place: the tie survives it
    buffers = dict(loss.named_buffers())  # the action box and noise scales stay: only the weights move
    state = {k: v.clone() + (0 if k in buffers else 1) for k, v in loss.state_dict().items()}
    loss.load_state_dict(state)
    assert torch.equal(critic.module[0].weight, loss.qvalue_network_params["module", "0", "weight"][0])
    # a dtype/device move reallocates Q1: the module is re-tied (and moves with it), the bounds move
    loss.double()
    assert critic.module[0].weight.dtype == torch.float64
    assert (
        critic.module[0].weight.data_ptr() == loss.qvalue_network_params["module", "0", "weight"].data_ptr()
    )
    assert loss.vertex_adversary.low.dtype == loss._target_vertex_search.high.dtype == torch.float64
    assert next(actor.parameters()).dtype == torch.float64  # its parameters are the loss's
    assert torch.isfinite(
        loss.loss_value(batch().apply(lambda x: x.double() if x.is_floating_point() else x))[0]
    )
    # and the soft update moves the twin targets
    targets = loss.target_qvalue_network_params.clone()
    SoftUpdate(loss, tau=0.5).step()
    key = ("module", "0", "weight")
    assert not torch.equal(targets[key], loss.target_qvalue_network_params[key])


def test_a_move_to_the_meta_device_re_ties_the_critic_module():
    """``loss.to("meta")`` (how a model is sized without memory) leaves the module's own tensors behind,
    and ``.data =`` cannot change a tensor's type: the tie gives the module new parameters on Q1's
    storage instead, so the module, Q1 and the vertex box all end on the meta device."""
    actor, critic, _ = nets(5)
    loss = ear_loss(actor, critic, 0.1).to("meta")
    assert {p.device.type for p in critic.parameters()} == {"meta"}
    assert loss.qvalue_network_params["module", "0", "weight"].device.type == "meta"
    assert all(isinstance(p, torch.nn.Parameter) for p in critic.parameters())
    assert loss.vertex_adversary.low.device.type == loss._target_vertex_search.high.device.type == "meta"


def test_errors_and_box_defaults():
    actor, critic, adversary = nets()
    with pytest.raises(ValueError, match="got no adversary"):
        RobustTD3Loss(actor, critic, alpha=0.1)
    with pytest.raises(ValueError, match="same critic object"):
        RobustTD3Loss(actor, critic, adversary=VertexAdversaryModule(make_critic(N_OBS, N_ACT), SPEC, 0.1))
    with pytest.raises(ValueError, match=r"noise_clip=-0.1 must be >= 0"):
        RobustTD3Loss(actor, critic, noise_clip=-0.1)
    with pytest.raises(TypeError, match="RobustTD3Loss it plays against"):
        ARTD3AdversaryLoss(actor, adversary)
    no_spec = make_critic(N_OBS, 0, keys=("observation",))  # a module that declares no action box
    with pytest.raises(ValueError, match="pass action_spec="):
        RobustTD3Loss(no_spec, critic)
    loss = RobustTD3Loss(actor, critic)  # the box is the actor's spec
    assert torch.equal(loss.min_action, SPEC.space.low) and torch.equal(loss.max_action, SPEC.space.high)
    ar = RobustTD3Loss(actor, deepcopy(critic), adversary=adversary, alpha=0.1)
    ar.make_value_estimator()
    with pytest.raises(KeyError, match=r"RobustTD3Loss\(alpha=0.1\) found neither"):
        ar.loss_value(batch(adversary=False, executed=False))
    # another network than the one the TD3 loss holds would train an adversary no TD target uses
    with pytest.raises(
        ValueError, match=r"got Actor, not the adversary network the RobustTD3Loss holds \(Actor\)"
    ):
        ARTD3AdversaryLoss(ar, deepcopy(adversary))
    with pytest.raises(ValueError, match=r"RobustTD3Loss holds \(none\).*RobustTD3Loss\(adversary=\.\.\.\)"):
        ARTD3AdversaryLoss(loss, adversary)


# ---------------------------------------------------------------------- algorithms and trainer


def test_delayed_schedule():
    plain = UpdateSchedule(has_adversary=True, update_ratio=3, schedule="alternate")
    same = DelayedUpdateSchedule.delaying(plain, 1)
    assert [same.players(t) for t in range(8)] == [plain.players(t) for t in range(8)]
    assert all(same.update_targets(t) and plain.update_targets(t) for t in range(8))
    delayed = DelayedUpdateSchedule.delaying(plain, 3)
    assert [delayed.players(t) for t in range(9)] == [(False, False)] * 2 + [plain.players(0)] + [
        (False, False)
    ] * 2 + [plain.players(1)] + [(False, False)] * 2 + [plain.players(2)]
    with pytest.raises(ValueError, match="policy_delay=0"):
        DelayedUpdateSchedule(has_adversary=False, policy_delay=0)


def test_algorithms_labels_and_noise_scaled_to_the_box():
    assert TD3().label == "TD3" and EARTD3().label == "EAR-TD3"
    assert ARTD3(ARTD3Config(update_ratio=1)).label == "AR-TD3 (1:1)"
    info = {"algo": "ar_td3", "update_ratio": 10, "schedule": "alternate"}
    assert label_of(info) == "AR-TD3 (10:1, alternate)"
    actor, critic, _ = nets()
    loss, none = TD3().make_losses(actor, critic, None, TD3().alpha_schedule(0.3), gamma=0.99)
    assert none is None and loss.alpha == 0.0
    half = (SPEC.space.high - SPEC.space.low) / 2  # [1.0, 1.0, 0.4]
    torch.testing.assert_close(loss.policy_noise, 0.2 * half)
    torch.testing.assert_close(loss.noise_clip, 0.5 * half)
    assert "policy_noise" in dict(loss.named_buffers())  # moves with the loss


@pytest.mark.parametrize(("vmap_critics", "loop"), [(None, True), (True, False), (False, True)])
def test_vmap_critics_picks_torchrls_vmap_or_loop(vmap_critics, loop):
    """``algo.vmap_critics``: null is the loop on a CPU (vmap on CUDA), a bool is TorchRL's flag negated."""
    actor, critic, _ = nets()
    loss, _ = TD3(TD3Config(vmap_critics=vmap_critics)).make_losses(
        actor, critic, None, TD3().alpha_schedule(0.0), gamma=0.99
    )
    assert loss.deactivate_vmap is loop
    assert critics_in_a_loop(vmap_critics, critic) is loop


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["algo=td3", "algo.policy_delay=0"], "policy_delay=0"),
        (["algo=ear_td3", "algo.policy_noise=-0.2"], "policy_noise=-0.2"),
        (["algo=ar_td3", "algo.update_ratio=0"], "update_ratio=0"),
    ],
)
def test_config_validation(overrides, match):
    with pytest.raises(ValueError, match=match):
        validate_config(compose_config([*TINY, *overrides]))


def test_schemas_compose_and_reject_other_algorithms_keys():
    for algo, extra in (("td3", []), ("ar_td3", ["algo.update_ratio=10"]), ("ear_td3", ["algo.search=auto"])):
        cfg = compose_config(["env=Humanoid-v4", f"algo={algo}", *extra])
        validate_config(cfg)
        assert (cfg.algo.policy_delay, cfg.algo.policy_noise, cfg.algo.noise_clip) == (2, 0.2, 0.5)
    with pytest.raises(Exception, match="update_ratio"):
        compose_config(["algo=td3", "algo.update_ratio=10"])


@pytest.mark.parametrize(("algo", "adversary_updates"), [("ar_td3", 3), ("ear_td3", 0)])
def test_trainer_delays_actor_and_target_updates(tmp_path, algo, adversary_updates):
    cfg = compose_config([*TINY, f"algo={algo}", "alpha=0.2"])
    trainer = Trainer(cfg, tmp_path)
    loss = trainer.loss
    assert isinstance(loss, RobustTD3Loss) and loss.alpha == 0.2
    # the critic optimiser steps the loss's twin critics, not the critic module's own parameters
    stepped = {id(p) for g in trainer.optimisers["critic"].param_groups for p in g["params"]}
    assert stepped == {id(p) for p in loss.qvalue_network_params.parameters()}
    trainer.buffer.extend(trainer.env.rollout(64, break_when_any_done=False).reshape(-1))

    def snapshot():
        return (
            loss.target_qvalue_network_params.clone(),
            loss.target_actor_network_params.clone(),
            loss.actor_network_params.clone(),
        )

    for step in range(6):
        before = snapshot()
        trainer.update(trainer.buffer.sample())
        after = snapshot()
        delayed_step = step % 2 == 1  # policy_delay = 2: the actor and targets after every 2nd critic step
        for old, new in zip(before, after, strict=True):
            assert (old != new).any() == delayed_step, step
    s = trainer.state
    assert (s.updates, s.critic_updates, s.actor_updates, s.adversary_updates) == (6, 6, 3, adversary_updates)
    # the agent's critic (collection, evaluation attack, checkpoints) is the trained Q1
    for key, value in TensorDict.from_module(trainer.agent.critic).items(True, True):
        assert torch.equal(value, loss.qvalue_network_params.data[0].get(key))
    assert torch.isfinite(torch.tensor(trainer.vertex_q_gap(trainer.buffer.sample())))


def test_trainer_state_round_trip_keeps_the_tie(tmp_path):
    cfg = compose_config([*TINY, "algo=ear_td3", "alpha=0.2"])
    first = Trainer(cfg, tmp_path / "a")
    first.buffer.extend(first.env.rollout(32, break_when_any_done=False).reshape(-1))
    for _ in range(2):
        first.update(first.buffer.sample())
    second = Trainer(cfg, tmp_path / "b")
    second.load_state_dict(first.state_dict())
    for (key, a), b in zip(first.loss.state_dict().items(), second.loss.state_dict().values(), strict=True):
        assert torch.equal(a, b), key
    critic, q1 = TensorDict.from_module(second.agent.critic), second.loss.qvalue_network_params.data[0]
    assert all(torch.equal(critic.get(k), q1.get(k)) for k in critic.keys(True, True))
    assert second.state.actor_updates == 1


def test_ear_td3_trains_end_to_end(tmp_path):
    cfg = compose_config(
        [*TINY, "algo=ear_td3", "alpha=0.1", "train.total_frames=200", "train.init_random_frames=100",
         "train.eval_episodes=1", "env.max_episode_steps=50"]
    )  # fmt: skip
    result = train(cfg, tmp_path)
    assert result["status"] == "complete" and result["algo"] == "ear_td3"
    assert result["updates"] == {"critic": 100, "actor": 50, "adversary": 0}
    assert json.loads((tmp_path / "result.json").read_text())["search"] == "exhaustive"
    assert train(cfg, tmp_path)["finished_at"] == result["finished_at"]  # a finished run is not retrained
