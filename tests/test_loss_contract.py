"""TorchRL's loss contract for RobustDDPGLoss and ARDDPGAdversaryLoss.

Modelled on TorchRL's own ``TestDDPG`` / ``LossModuleTestBase`` checks (test/objectives in
pytorch/rl): the same mock networks (a linear actor, a critic reading an extra ``state``
key), the same kinds of assertion (input left steady, keys configurable, keyword calls,
reductions, parameter resets), plus the claim this package makes: at ``alpha=0`` the
loss *is* ``DDPGLoss``, output by output and gradient by gradient, under the update
TorchRL's scripts run.
"""

from __future__ import annotations

import inspect
from copy import deepcopy

import pytest
import torch
import torch._dynamo
from tensordict import TensorDict, assert_allclose_td
from tensordict.nn import TensorDictModule
from torch import nn
from torch._dynamo.testing import CompileCounter
from torchrl.data import Bounded
from torchrl.modules import Actor, ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate
from torchrl.objectives.utils import ValueEstimators

from torchrl_robust import ARDDPGAdversaryLoss, RobustDDPGLoss, VertexAdversaryModule, mix_actions

OBS, STATE, ACT, B, T = 3, 8, 4, 8, 4
SPEC = Bounded(-torch.ones(ACT), torch.ones(ACT), (ACT,))


# ---------------------------------------------------------------------- mocks
class _Critic(nn.Module):
    def __init__(self, n_act: int = ACT) -> None:
        super().__init__()
        self.linear = nn.Linear(OBS + STATE + n_act, 1)

    def forward(self, obs: torch.Tensor, state: torch.Tensor, *actions: torch.Tensor) -> torch.Tensor:
        return self.linear(torch.cat([obs, state, *actions], -1))


def mock_actor(out_key: str = "action") -> Actor:
    return Actor(nn.Linear(OBS, ACT), spec=SPEC, in_keys=["observation"], out_keys=[out_key], safe=True)


def mock_critic(action_key: str = "action", out_key: str = "state_action_value") -> ValueOperator:
    return ValueOperator(_Critic(), in_keys=["observation", "state", action_key], out_keys=[out_key])


def mock_nets(seed: int = 0, action_key: str = "action", out_key: str = "state_action_value"):
    """Actor, critic and adversary actor; the same seed gives the same weights."""
    torch.manual_seed(seed)
    return (
        mock_actor(action_key),
        mock_critic(action_key, out_key),
        mock_actor("adversary_action"),
    )


def mock_data(seed: int = 0, batch: tuple[int, ...] = (B,), noisy_execution: bool = True) -> TensorDict:
    """A replay batch; ``noisy_execution`` makes the executed action differ from the mix."""
    g = torch.Generator().manual_seed(seed)

    def randn(*shape):
        return torch.randn(*batch, *shape, generator=g)

    action, adversary = randn(ACT).clamp(-1, 1), randn(ACT).sign()
    executed = mix_actions(action, adversary, 0.3)
    if noisy_execution:
        executed = (executed + 0.1 * randn(ACT)).clamp(-1, 1)
    terminated = torch.zeros(*batch, 1, dtype=torch.bool)
    terminated.view(-1)[::3] = True
    td = TensorDict(
        {
            "observation": randn(OBS),
            "state": randn(STATE),
            "action": action,
            "adversary_action": adversary,
            "collector": {"traj_ids": torch.zeros(*batch, dtype=torch.long)},  # not read by the loss
            "next": {
                "observation": randn(OBS),
                "state": randn(STATE),
                "reward": randn(1),
                "done": terminated.clone(),
                "terminated": terminated,
                "executed_action": executed,
            },
        },
        list(batch),
    )
    if len(batch) == 2:
        td.names = [None, "time"]
    return td


def make_robust(kind: str, actor, critic, adversary, alpha: float, **kwargs) -> RobustDDPGLoss:
    if kind == "none":
        return RobustDDPGLoss(actor, critic, alpha=alpha, **kwargs)
    if kind in ("exhaustive", "sign"):
        adv = VertexAdversaryModule(critic, SPEC, alpha, search=kind)
        return RobustDDPGLoss(actor, critic, adversary=adv, alpha=alpha, **kwargs)
    return RobustDDPGLoss(actor, critic, adversary=adversary, alpha=alpha, **kwargs)


def ddpg_pair(kind: str = "none", seed: int = 0, **kwargs) -> tuple[RobustDDPGLoss, DDPGLoss]:
    """RobustDDPGLoss(alpha=0) and DDPGLoss on two identical, independent sets of networks."""
    ours = make_robust(kind, *mock_nets(seed), 0.0, **kwargs)
    actor, critic, _ = mock_nets(seed)
    ref = DDPGLoss(actor, critic, **kwargs)
    if kwargs.get("delay_actor", False) or kwargs.get("delay_value", True):
        for loss in (ours, ref):
            SoftUpdate(loss, tau=0.1)  # an updater is associated: no target-network warning
    return ours, ref


def assert_same_outputs(out: TensorDict, ref: TensorDict) -> None:
    """Same keys, values, shapes, dtypes, and the same entries carrying gradients."""
    assert set(out.keys()) == set(ref.keys())
    for key, expected in ref.items():
        got = out[key]
        assert got.shape == expected.shape, key
        assert got.dtype == expected.dtype, key
        assert got.requires_grad == expected.requires_grad, key
        torch.testing.assert_close(got, expected, rtol=1e-6, atol=1e-6, msg=key)


def assert_same_grads(loss: RobustDDPGLoss, ref: DDPGLoss) -> None:
    """DDPGLoss's parameters get the same gradients; any adversary network gets none."""
    ours, theirs = dict(loss.named_parameters()), dict(ref.named_parameters())
    assert set(theirs) <= set(ours)
    assert all(n.startswith("adversary_network_params") for n in set(ours) - set(theirs))
    assert all(p.grad is None or not p.grad.any() for n, p in ours.items() if n not in theirs)
    for name, p in theirs.items():
        assert (p.grad is None) == (ours[name].grad is None), name
        if p.grad is not None:
            torch.testing.assert_close(ours[name].grad, p.grad, rtol=1e-6, atol=1e-6, msg=name)


def sota_backward(out: TensorDict, how: str) -> None:
    if how == "sum_all":  # e.g. loss_td.sum(reduce=True).backward()
        out.sum(reduce=True).backward()
    else:  # sum(v for k, v in loss_td.items() if k.startswith("loss_")).backward()
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()


def _trainable(loss) -> list[torch.Tensor]:
    return [p for p in loss.parameters() if p.requires_grad]


def _is_zero(params) -> bool:
    return all(p.grad is None or (p.grad == 0).all() for p in params.values(True, True))


# ------------------------------------------ 1. every DDPGLoss argument is accepted
def test_signature_covers_every_ddpg_loss_argument():
    ours = inspect.signature(RobustDDPGLoss.__init__).parameters
    for name, param in inspect.signature(DDPGLoss.__init__).parameters.items():
        assert name in ours, f"RobustDDPGLoss.__init__ drops DDPGLoss's {name!r}"
        assert ours[name].kind == param.kind, name
        assert ours[name].default == param.default, name


def test_gamma_raises_torchrl_deprecation_error():
    actor, critic, _ = mock_nets()
    with pytest.raises(TypeError) as theirs:
        DDPGLoss(actor, critic, gamma=0.9)
    with pytest.raises(TypeError) as ours:
        RobustDDPGLoss(actor, critic, alpha=0.0, gamma=0.9)
    assert str(ours.value) == str(theirs.value)
    assert "make_value_estimator" in str(ours.value)


@pytest.mark.parametrize("use_prioritized_weights", [False, True, "auto"])
def test_use_prioritized_weights_is_forwarded(use_prioritized_weights):
    ours, ref = ddpg_pair(use_prioritized_weights=use_prioritized_weights)
    assert ours.use_prioritized_weights == use_prioritized_weights
    data = mock_data().exclude(("next", "executed_action"))
    data["priority_weight"] = torch.linspace(0.1, 2.0, B)
    assert_same_outputs(ours(data.clone()), ref(data.clone()))
    unweighted = ours(data.exclude("priority_weight"))["loss_value"]
    weighted = ours(data.clone())["loss_value"]
    assert torch.allclose(weighted, unweighted) == (not use_prioritized_weights)


# --------------------------------- 4. alpha = 0 is DDPGLoss under TorchRL's updates
@pytest.mark.parametrize("kind", ["none", "exhaustive", "network"])
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"delay_actor": True, "delay_value": True},
        {"delay_actor": False, "delay_value": False},
        {"loss_function": "smooth_l1", "separate_losses": True},
        {"reduction": "sum"},
    ],
)
@pytest.mark.parametrize("how", ["sum_all", "sum_loss_keys"])
def test_alpha_zero_is_ddpg_loss_under_sota_backward(kind, kwargs, how):
    ours, ref = ddpg_pair(kind, **kwargs)
    data = mock_data().exclude(("next", "executed_action"))  # DDPGLoss trains on "action"
    data_ours, data_ref = data.clone(), data.clone()
    out, expected = ours(data_ours), ref(data_ref)
    assert_same_outputs(out, expected)
    torch.testing.assert_close(data_ours["td_error"], data_ref["td_error"])
    sota_backward(out, how)
    sota_backward(expected, how)
    assert_same_grads(ours, ref)


@pytest.mark.parametrize("estimator", [ValueEstimators.TD0, ValueEstimators.TD1, ValueEstimators.TDLambda])
def test_alpha_zero_is_ddpg_loss_for_every_value_estimator(estimator):
    ours, ref = ddpg_pair("exhaustive", delay_actor=True)
    for loss in (ours, ref):
        loss.make_value_estimator(estimator, gamma=0.9)
    data = mock_data(batch=(B, T)).exclude(("next", "executed_action"))
    out, expected = ours(data.clone()), ref(data.clone())
    assert_same_outputs(out, expected)
    sota_backward(out, "sum_all")
    sota_backward(expected, "sum_all")
    assert_same_grads(ours, ref)


@pytest.mark.parametrize("reduction", [None, "none", "mean", "sum"])
@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_reduction(reduction, kind):
    loss = make_robust(kind, *mock_nets(), 0.2, reduction=reduction)
    out = loss(mock_data())
    for key in ("loss_actor", "loss_value"):
        assert out[key].shape == (torch.Size([B]) if reduction == "none" else torch.Size([])), key


# --------------------------------------------- 2. the action key follows the actor
def test_action_key_is_inferred_from_the_actor():
    actor, critic, _ = mock_nets(action_key="act")
    ref = DDPGLoss(actor, critic)
    ours = RobustDDPGLoss(*mock_nets(action_key="act")[:2], alpha=0.0)
    assert ours.tensor_keys.action == "act"
    assert "act" in ours.in_keys
    data = mock_data().rename_key_("action", "act").exclude(("next", "executed_action"))
    assert_same_outputs(ours(data.clone()), ref(data.clone()))


def test_action_key_is_inferred_at_alpha_above_zero():
    actor, critic, adversary = mock_nets(action_key="act")
    vertex = VertexAdversaryModule(critic, SPEC, 0.2, action_key="act")
    data = mock_data().rename_key_("action", "act").exclude(("next", "executed_action"))
    for adv in (vertex, adversary):
        loss = RobustDDPGLoss(actor, critic, adversary=adv, alpha=0.2)
        assert loss.tensor_keys.action == "act"
        out = loss(data.clone())
        sota_backward(out, "sum_loss_keys")
        assert all(torch.isfinite(out[k]).all() for k in out.keys())


def test_ambiguous_action_key_names_set_keys():
    """Two actor outputs the critic reads: no guess, an error naming the fix, then it works."""
    torch.manual_seed(0)

    class TwoHeads(nn.Module):
        def __init__(self):
            super().__init__()
            self.linear = nn.Linear(OBS, 2 * ACT)

        def forward(self, obs):
            return self.linear(obs).tanh().chunk(2, -1)

    def nets():
        torch.manual_seed(0)
        actor = TensorDictModule(TwoHeads(), in_keys=["observation"], out_keys=["a1", "a2"])
        critic = ValueOperator(
            _Critic(2 * ACT), in_keys=["observation", "state", "a1", "a2"], out_keys=["state_action_value"]
        )
        return actor, critic

    ours = RobustDDPGLoss(*nets(), alpha=0.0)
    assert ours.tensor_keys.action == "action"  # left unguessed
    data = mock_data().exclude("action", ("next", "executed_action"))
    data["a1"], data["a2"] = data["adversary_action"], -data["adversary_action"]
    with pytest.raises(KeyError, match=r"set_keys\(action="):
        ours(data.clone())
    ours.set_keys(action="a1")
    assert_same_outputs(ours(data.clone()), DDPGLoss(*nets())(data.clone()))


# ---------------------- 3. in_keys hold what the loss reads: dispatch and select work
@pytest.mark.parametrize("kind", ["none", "exhaustive", "network"])
def test_in_keys_hold_the_adversary_and_executed_action(kind):
    loss = make_robust(kind, *mock_nets(), 0.0 if kind == "none" else 0.2)
    assert {"adversary_action", ("next", "executed_action"), "action"} <= set(loss.in_keys)
    if kind == "network":
        assert {"observation", ("next", "observation")} <= set(loss.in_keys)
    loss.set_keys(adversary_action="adv", executed_action=("next", "ran"))
    assert {"adv", ("next", "ran")} <= set(loss.in_keys)
    assert not {"adversary_action", ("next", "executed_action")} & set(loss.in_keys)


@pytest.mark.parametrize("kind", ["exhaustive", "sign", "network"])
def test_selecting_in_keys_keeps_the_loss(kind):
    loss = make_robust(kind, *mock_nets(), 0.3)
    data = mock_data()
    full = loss(data.clone())
    selected = loss(data.select(*loss.in_keys, strict=False))
    assert_allclose_td(selected, full)


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_keyword_call_matches_tensordict_call(kind):
    """TorchRL's ``loss(**kwargs)`` (dispatch) form, at alpha > 0, with and without out-key selection."""
    loss = make_robust(kind, *mock_nets(), 0.3)
    data = mock_data()
    # TorchRL's keyword form: one argument per in_key, nested keys joined by "_"
    kwargs = dict(data.select(*loss.in_keys, strict=False).flatten_keys("_").items())
    by_td = loss(data.clone())
    by_kwargs = loss(**kwargs)
    assert len(by_kwargs) == len(loss.out_keys)
    for key, value in zip(loss.out_keys, by_kwargs, strict=True):
        torch.testing.assert_close(value, by_td[key], msg=key)
    loss.select_out_keys("loss_actor", "target_value")
    loss_actor, target_value = loss(**kwargs)
    torch.testing.assert_close(loss_actor, by_td["loss_actor"])
    torch.testing.assert_close(target_value, by_td["target_value"])


def test_adversary_loss_keyword_call():
    actor, critic, adversary = mock_nets()
    loss = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.3)
    data = mock_data()
    by_td = loss(data.clone())
    loss_adversary, adversary_value = loss(**dict(data.select(*loss.in_keys).flatten_keys("_").items()))
    torch.testing.assert_close(loss_adversary, by_td["loss_adversary"])
    torch.testing.assert_close(adversary_value, by_td["adversary_value"])


# ----------------------------------------------------- LossModuleTestBase checks
@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_input_is_left_steady(kind):
    """Like TorchRL's ``_check_td_steady``: the loss writes td_error and changes nothing else."""
    loss = make_robust(kind, *mock_nets(), 0.3)
    data = mock_data()
    before = data.clone()
    loss(data)
    assert set(data.keys(True, True)) == set(before.keys(True, True)) | {"td_error"}
    assert_allclose_td(data.exclude("td_error"), before)


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_losses_are_independent(kind):
    """As TorchRL's test_ddpg: loss_actor moves the actor only, loss_value the critic only."""
    loss = make_robust(kind, *mock_nets(), 0.3, delay_actor=True)
    out = loss(mock_data())
    out["loss_actor"].backward(retain_graph=True)
    assert _is_zero(loss.value_network_params) and not _is_zero(loss.actor_network_params)
    loss.zero_grad()
    out["loss_value"].backward()
    assert _is_zero(loss.actor_network_params) and not _is_zero(loss.value_network_params)
    if kind == "network":
        assert _is_zero(loss.adversary_network_params)


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_tensordict_keys(kind):
    loss = make_robust(kind, *mock_nets(), 0.2)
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
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        deepcopy(loss).set_keys(unknown_key="x")
    for key, value in defaults.items():
        assert getattr(loss.tensor_keys, key) == value
    renamed = deepcopy(loss)
    renamed.set_keys(**{key: "test1" for key in defaults})
    for key in defaults:
        assert getattr(renamed.tensor_keys, key) == "test1"
    renamed.make_value_estimator(ValueEstimators.TD0)
    for key in ("reward", "done", "terminated"):
        assert getattr(renamed.value_estimator.tensor_keys, key) == "test1"
    assert renamed.value_estimator.tensor_keys.value == "test1"


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_reset_parameters_recursive(kind):
    loss = make_robust(kind, *mock_nets(), 0.2, delay_actor=True)
    names = [n for n in loss._modules if n.endswith("_params")]
    assert {"target_actor_network_params", "target_value_network_params"} <= set(names)
    with torch.no_grad():
        for name in names:
            getattr(loss, name).apply_(lambda t: t.add_(1000))
    shifted = {name: getattr(loss, name).clone() for name in names}
    loss.reset_parameters_recursive()
    for name in names:
        assert (getattr(loss, name) != shifted[name]).any(), name


@pytest.mark.parametrize("kind", ["exhaustive", "network"])
def test_state_dict_round_trip(kind):
    loss = make_robust(kind, *mock_nets(0), 0.2, delay_actor=True)
    other = make_robust(kind, *mock_nets(1), 0.2, delay_actor=True)
    data = mock_data()
    assert not torch.allclose(loss(data.clone())["loss_value"], other(data.clone())["loss_value"])
    other.load_state_dict(loss.state_dict())
    assert_allclose_td(other(data.clone()), loss(data.clone()))


# ------------------------------------------------ 5. torch.compile: no extra breaks
def _compile_counts(loss, batches: int = 2) -> tuple[int, int]:
    """(graphs compiled for the first call, frames recompiled over ``batches - 1`` more calls).

    The first number is 1 + the graph breaks (``torch._dynamo.explain`` gives the same
    count; a counting backend needs one compile pass instead of two, and no Inductor).
    """
    if isinstance(loss, DDPGLoss):
        # built now, as a trainer does: the lazy default estimator would cost every
        # DDPG-style loss one recompile (its first call adds a submodule)
        loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
    torch._dynamo.reset()
    counter = CompileCounter()
    compiled = torch.compile(loss, backend=counter)
    compiled(mock_data(0))
    graphs = counter.frame_count
    for seed in range(1, batches):
        compiled(mock_data(seed))
    return graphs, counter.frame_count - graphs


@pytest.fixture(scope="module")
def ddpg_compile_counts():
    actor, critic, _ = mock_nets()
    return _compile_counts(DDPGLoss(actor, critic, delay_actor=True))


@pytest.mark.parametrize("which", ["adversary_loss", "ar_ddpg", "ear_ddpg"])
def test_compile_is_no_worse_than_ddpg_loss(which, ddpg_compile_counts):
    actor, critic, adversary = mock_nets()
    if which == "adversary_loss":
        loss = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.2)
    else:
        loss = make_robust("network" if which == "ar_ddpg" else "exhaustive", actor, critic, adversary, 0.2)
    graphs, recompiles = _compile_counts(loss)
    ddpg_graphs, ddpg_recompiles = ddpg_compile_counts
    assert graphs <= ddpg_graphs, f"{which}: {graphs} graphs (1 + graph breaks) vs DDPGLoss's {ddpg_graphs}"
    assert recompiles <= ddpg_recompiles, f"{which}: {recompiles} recompiles vs DDPGLoss's {ddpg_recompiles}"


# ------------------------------------------- 6. dtype and device moves of the loss
@pytest.mark.parametrize("search", ["exhaustive", "sign"])
def test_double_reaches_the_vertex_bounds(search):
    loss = make_robust(search, *mock_nets(), 0.3, delay_actor=True)
    keys = set(loss.state_dict())
    loss.double()
    vertex = loss.vertex_adversary
    assert vertex.low.dtype == vertex.high.dtype == torch.float64
    assert set(loss.state_dict()) == keys  # the bounds are not registered as loss state
    assert all(p.dtype == torch.float64 for p in loss.parameters())
    data = mock_data().apply(lambda t: t.double() if t.is_floating_point() else t)
    out = loss(data)
    assert all(v.dtype == torch.float64 for v in out.values())
    sota_backward(out, "sum_all")
    assert all(p.grad.dtype == torch.float64 for p in _trainable(loss))
    td = loss.actor_network(data.select("observation", "state").clone())
    with loss.value_network_params.to_module(loss.value_network):
        chosen = vertex(td)["adversary_action"]
    assert chosen.dtype == torch.float64
    assert ((chosen == vertex.low) | (chosen == vertex.high)).all()
    loss.float()
    assert vertex.low.dtype == torch.float32
    assert loss(mock_data())["loss_actor"].dtype == torch.float32


def test_device_move_reaches_the_vertex_bounds():
    loss = make_robust("exhaustive", *mock_nets(), 0.3)
    loss.to("meta")
    assert loss.vertex_adversary.low.device.type == loss.vertex_adversary.high.device.type == "meta"
    assert all(p.device.type == "meta" for p in loss.parameters())
