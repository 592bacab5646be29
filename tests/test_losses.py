import pytest
import torch
from conftest import make_actor, make_critic
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import DDPGLoss, SoftUpdate

from torchrl_robust import ARDDPGAdversaryLoss, RobustDDPGLoss, VertexAdversaryModule, mix_actions

N_OBS, N_ACT, B = 6, 3, 32
SPEC = Bounded(low=torch.tensor([-1.0, 0.0, -0.4]), high=torch.tensor([1.0, 2.0, 0.4]))


def batch(seed=0, with_executed=True, terminated_every=4, truncated_every=5):
    g = torch.Generator().manual_seed(seed)
    action, adversary = SPEC.rand((B,)), SPEC.rand((B,))
    idx = torch.arange(B).unsqueeze(-1)
    terminated = idx % terminated_every == 0
    truncated = idx % truncated_every == 0
    td = TensorDict(
        {
            "observation": torch.randn(B, N_OBS, generator=g),
            "action": action,
            "adversary_action": adversary,
            ("next", "observation"): torch.randn(B, N_OBS, generator=g),
            ("next", "reward"): torch.randn(B, 1, generator=g),
            ("next", "terminated"): terminated,
            ("next", "truncated"): truncated,
            ("next", "done"): terminated | truncated,
        },
        [B],
    )
    if with_executed:
        td["next", "executed_action"] = mix_actions(action, adversary, 0.1)
    return td


def nets(seed=0):
    torch.manual_seed(seed)
    actor, critic = make_actor(N_OBS, SPEC), make_critic(N_OBS, N_ACT)
    adversary = make_actor(N_OBS, SPEC, out_key="adversary_action")
    return actor, critic, adversary


def grads_of(module):
    return [p.grad for p in module.parameters()]


def has_grad(module):
    return any(g is not None and g.abs().sum() > 0 for g in grads_of(module))


def ear_loss(actor, critic, alpha=0.1, **kw):
    return RobustDDPGLoss(
        actor,
        critic,
        adversary=VertexAdversaryModule(critic, SPEC, alpha),
        alpha=alpha,
        delay_actor=True,
        **kw,
    )


def test_alpha_zero_matches_ddpg_loss():
    actor, critic, _ = nets()
    ours = RobustDDPGLoss(actor, critic, adversary=None, alpha=0.0, delay_actor=True)
    ref = DDPGLoss(actor, critic, delay_actor=True)
    for loss in (ours, ref):
        loss.make_value_estimator(gamma=0.97)
    data = batch(with_executed=False)
    a, b = ours(data.clone()), ref(data.clone())
    for key in ("loss_actor", "loss_value", "pred_value", "target_value"):
        torch.testing.assert_close(a[key], b[key], rtol=1e-6, atol=1e-6)


def test_alpha_zero_vertex_adversary_matches_ddpg_loss():
    actor, critic, _ = nets(1)
    ours = ear_loss(actor, critic, alpha=0.0)
    ref = DDPGLoss(actor, critic, delay_actor=True)
    data = batch(1, with_executed=False)
    a, b = ours(data.clone()), ref(data.clone())
    for key in ("loss_actor", "loss_value", "target_value"):
        torch.testing.assert_close(a[key], b[key], rtol=1e-6, atol=1e-6)


def test_ear_actor_loss_moves_only_the_actor():
    actor, critic, _ = nets()
    loss = ear_loss(actor, critic)
    loss(batch())["loss_actor"].backward()
    assert has_grad(actor) and not has_grad(critic)


def test_value_loss_moves_only_the_critic():
    actor, critic, adversary = nets()
    for loss in (ear_loss(actor, critic), RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.1)):
        actor.zero_grad(set_to_none=True)
        critic.zero_grad(set_to_none=True)
        loss(batch())["loss_value"].backward()
        assert has_grad(critic) and not has_grad(actor) and not has_grad(adversary)


def test_ar_actor_loss_moves_only_the_actor():
    actor, critic, adversary = nets()
    loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.1)
    loss(batch())["loss_actor"].backward()
    assert has_grad(actor) and not has_grad(critic) and not has_grad(adversary)


def test_adversary_loss_moves_only_the_adversary():
    actor, critic, adversary = nets()
    loss = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.1)
    out = loss(batch())
    out["loss_adversary"].backward()
    assert has_grad(adversary) and not has_grad(actor) and not has_grad(critic)


def test_adversary_loss_value_is_the_mixed_q():
    actor, critic, adversary = nets()
    data = batch()
    out = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.2)(data)
    td = data.select("observation").clone()
    with torch.no_grad():
        mixed = mix_actions(actor(td.clone())["action"], adversary(td.clone())["adversary_action"], 0.2)
        td["action"] = mixed
        q = critic(td)["state_action_value"].mean()
    torch.testing.assert_close(out["loss_adversary"], q)


def test_ear_actor_loss_is_q_at_worst_vertex():
    """Danskin: the actor loss is -min_v Q(s, mix(π(s), v)) computed at the argmin vertex."""
    actor, critic, _ = nets()
    data = batch()
    loss = ear_loss(actor, critic, alpha=0.3)
    out = loss(data)
    td = data.select("observation").clone()
    with torch.no_grad():
        td = actor(td)
        search = VertexAdversaryModule(critic, SPEC, 0.3, min_value_key="q")
        q_min = search(td.clone())["q"]
    torch.testing.assert_close(out["loss_actor"], -q_min.mean(), rtol=1e-5, atol=1e-5)


def _target(loss, data):
    return loss(data.clone())["target_value"]


def test_perturbing_only_the_target_critic_changes_the_td_target():
    actor, critic, adversary = nets()
    for loss in (ear_loss(actor, critic), RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.1)):
        data = batch()
        before = _target(loss, data)
        pred_before = loss(data.clone())["pred_value"]
        with torch.no_grad():
            for p in loss.target_value_network_params.values(True, True):
                p.add_(0.5 * torch.randn_like(p))
        after = _target(loss, data)
        assert not torch.allclose(before, after)
        torch.testing.assert_close(loss(data.clone())["pred_value"], pred_before)  # live critic untouched


def test_perturbing_the_target_adversary_changes_the_td_target():
    actor, critic, adversary = nets()
    loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.5)
    data = batch()
    before = _target(loss, data)
    with torch.no_grad():
        for p in loss.target_adversary_network_params.values(True, True):
            p.add_(torch.randn_like(p))
    assert not torch.allclose(before, _target(loss, data))


def test_td_target_formula_ar():
    """r + γ(1-terminated)·Q'(s', mix(π'(s'), ā'(s'))): truncation bootstraps, termination does not."""
    actor, critic, adversary = nets()
    gamma, alpha = 0.9, 0.25
    loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=alpha, delay_actor=True)
    loss.make_value_estimator(gamma=gamma)
    with torch.no_grad():  # make targets differ from the live nets
        for params in (
            loss.target_actor_network_params,
            loss.target_value_network_params,
            loss.target_adversary_network_params,
        ):
            for p in params.values(True, True):
                p.add_(0.1 * torch.randn_like(p))
    data = batch()
    target = loss(data.clone())["target_value"]
    nxt = data["next"].select("observation").clone()
    with torch.no_grad():
        with loss.target_actor_network_params.to_module(actor):
            a = actor(nxt.clone())["action"]
        with loss.target_adversary_network_params.to_module(adversary):
            adv = adversary(nxt.clone())["adversary_action"]
        nxt["action"] = mix_actions(a, adv, alpha)
        with loss.target_value_network_params.to_module(critic):
            q_next = critic(nxt)["state_action_value"]
    expected = data["next", "reward"] + gamma * (~data["next", "terminated"]).float() * q_next
    torch.testing.assert_close(target, expected.squeeze(-1), rtol=1e-5, atol=1e-5)
    assert (data["next", "truncated"] & ~data["next", "terminated"]).any()


def test_td_target_ear_searches_target_critic_at_target_actor():
    actor, critic, _ = nets()
    alpha = 0.3
    loss = ear_loss(actor, critic, alpha=alpha)
    loss.make_value_estimator(gamma=0.99)
    with torch.no_grad():
        for params in (loss.target_actor_network_params, loss.target_value_network_params):
            for p in params.values(True, True):
                p.add_(0.2 * torch.randn_like(p))
    data = batch()
    target = loss(data.clone())["target_value"]
    nxt = data["next"].select("observation").clone()
    with torch.no_grad():
        with loss.target_actor_network_params.to_module(actor):
            nxt = actor(nxt)
        with loss.target_value_network_params.to_module(critic):
            q = VertexAdversaryModule(critic, SPEC, alpha, min_value_key="q")(nxt)["q"]
    expected = data["next", "reward"] + 0.99 * (~data["next", "terminated"]).float() * q
    torch.testing.assert_close(target, expected.squeeze(-1), rtol=1e-5, atol=1e-5)


def test_critic_trains_on_executed_action():
    actor, critic, _ = nets()
    loss = ear_loss(actor, critic)
    data = batch()
    data["next", "executed_action"] = SPEC.rand((B,))  # e.g. noisy execution: differs from the mix
    pred = loss(data.clone())["pred_value"]
    td = data.select("observation").clone()
    td["action"] = data["next", "executed_action"]
    with torch.no_grad():
        torch.testing.assert_close(pred, critic(td)["state_action_value"].squeeze(-1))
    # without the recorded key the mix of the stored actions is used
    data_no_exec = data.exclude(("next", "executed_action"))
    td["action"] = mix_actions(data["action"], data["adversary_action"], 0.1)
    with torch.no_grad():
        torch.testing.assert_close(
            loss(data_no_exec)["pred_value"], critic(td)["state_action_value"].squeeze(-1)
        )


def test_missing_executed_and_adversary_action_raises():
    actor, critic, _ = nets()
    data = batch(with_executed=False).exclude("adversary_action")
    with pytest.raises(KeyError, match="neither"):
        ear_loss(actor, critic)(data)


def test_soft_update_updates_every_target():
    actor, critic, adversary = nets()
    loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.1, delay_actor=True)
    updater = SoftUpdate(loss, tau=0.5)
    names = ("target_actor_network_params", "target_value_network_params", "target_adversary_network_params")
    before = {n: getattr(loss, n).clone() for n in names}
    with torch.no_grad():
        for p in [*actor.parameters(), *critic.parameters(), *adversary.parameters()]:
            p.add_(1.0)
    updater.step()
    for n in names:
        assert not (getattr(loss, n) == before[n]).all(), n


RENAMED = {
    "action": "act",
    "adversary_action": "adv",
    "executed_action": ("next", "ran"),
    "state_action_value": "q",
    "priority": "prio",
    "reward": "rew",
    "done": "fin",
    "terminated": "term",
}


def renamed_batch(data):
    """``data`` with every key the loss reads moved to its ``RENAMED`` name."""
    data = data.clone()
    for old, new in [
        ("action", "act"),
        ("adversary_action", "adv"),
        (("next", "executed_action"), ("next", "ran")),
        (("next", "reward"), ("next", "rew")),
        (("next", "done"), ("next", "fin")),
        (("next", "terminated"), ("next", "term")),
    ]:
        data.rename_key_(old, new)
    return data


def keyed_losses(kind):
    """The same networks behind a default-keys loss and a loss on ``RENAMED`` keys."""
    actor, critic, adversary = nets()
    actor_r = type(actor)(actor.module, spec=SPEC, in_keys=["observation"], out_keys=["act"], safe=True)
    critic_r = type(critic)(critic.module, in_keys=["observation", "act"], out_keys=["q"])
    if kind == "ear":
        adv = VertexAdversaryModule(critic, SPEC, 0.3)
        adv_r = VertexAdversaryModule(
            critic_r, SPEC, 0.3, action_key="act", adversary_action_key="adv", value_key="q"
        )
    else:
        adv = adversary
        adv_r = type(adversary)(
            adversary.module, spec=SPEC, in_keys=["observation"], out_keys=["adv"], safe=True
        )
    default = RobustDDPGLoss(actor, critic, adversary=adv, alpha=0.3, delay_actor=True)
    renamed = RobustDDPGLoss(actor_r, critic_r, adversary=adv_r, alpha=0.3, delay_actor=True)
    renamed.set_keys(**RENAMED)
    for loss in (default, renamed):
        loss.make_value_estimator(gamma=0.9)
    return default, renamed


@pytest.mark.parametrize("kind", ["ear", "ar"])
def test_set_keys_matches_the_default_keys_loss(kind):
    """Renaming every key (and the data with it) changes no output, no priority, no gradient."""
    default, renamed = keyed_losses(kind)
    data = batch()
    data["next", "executed_action"] = SPEC.rand((B,))  # noisy execution: differs from the mix
    data_r = renamed_batch(data)
    assert {"act", "adv", ("next", "ran"), ("next", "rew"), ("next", "fin"), ("next", "term")} <= set(
        renamed.in_keys
    )
    out = default(data)
    out.sum(reduce=True).backward()
    grads = [None if p.grad is None else p.grad.clone() for p in default.parameters()]
    default.zero_grad(set_to_none=True)
    out_r = renamed(data_r)
    out_r.sum(reduce=True).backward()
    assert set(out_r.keys()) == set(out.keys())
    for key in out.keys():
        torch.testing.assert_close(out_r[key], out[key], rtol=1e-6, atol=1e-6, msg=key)
    torch.testing.assert_close(data_r["prio"], data["td_error"])
    assert "td_error" not in data_r.keys()
    assert any(g is not None for g in grads)
    for g_r, g in zip([p.grad for p in renamed.parameters()], grads, strict=True):
        assert (g_r is None) == (g is None)
        if g is not None:
            torch.testing.assert_close(g_r, g, rtol=1e-6, atol=1e-6)


def test_alpha_setter_propagates_to_vertex_adversary():
    actor, critic, _ = nets()
    loss = ear_loss(actor, critic, alpha=0.1)
    loss.alpha = 0.05
    assert loss.vertex_adversary.alpha == 0.05
    with pytest.raises(ValueError, match="outside"):
        loss.alpha = 1.2


def test_errors():
    actor, critic, adversary = nets()
    with pytest.raises(ValueError, match="got no adversary"):
        RobustDDPGLoss(actor, critic, adversary=None, alpha=0.1)
    other_critic = make_critic(N_OBS, N_ACT)
    with pytest.raises(ValueError, match="same critic object"):
        RobustDDPGLoss(actor, critic, adversary=VertexAdversaryModule(other_critic, SPEC, 0.1), alpha=0.1)
    with pytest.raises(ValueError, match="outside"):
        ARDDPGAdversaryLoss(actor, critic, adversary, alpha=-0.5)
