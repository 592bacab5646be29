import itertools

import pytest
import torch
from conftest import make_critic, random_box
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded, Categorical, Composite, Unbounded

from torchrl_robust import VertexAdversaryModule, mix_actions

N_OBS = 5


def brute_force(critic, spec, alpha, obs, action):
    """Independent reference: a plain Python loop over itertools.product of the bounds."""
    low, high = spec.space.low.tolist(), spec.space.high.tolist()
    flat_obs, flat_act = obs.reshape(-1, obs.shape[-1]), action.reshape(-1, action.shape[-1])
    best = []
    for o, a in zip(flat_obs, flat_act):
        values = []
        for vertex in itertools.product(*zip(low, high)):
            v = torch.tensor(vertex)
            td = TensorDict({"observation": o, "action": (1 - alpha) * a + alpha * v}, [])
            values.append((critic(td)["state_action_value"].item(), v))
        best.append(min(values, key=lambda x: x[0]))
    return torch.stack([v for _, v in best]).reshape(action.shape), torch.tensor([q for q, _ in best])


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("batch", [(), (7,), (3, 5)])
def test_exhaustive_equals_brute_force(n, batch, generator):
    torch.manual_seed(n)
    spec = random_box(n, generator)
    critic = make_critic(N_OBS, n, activation=torch.nn.ReLU)
    adv = VertexAdversaryModule(critic, spec, alpha=0.3, min_value_key="q_min")
    obs, action = torch.randn(*batch, N_OBS), spec.rand(batch)
    td = adv(TensorDict({"observation": obs, "action": action}, batch))
    expected, q = brute_force(critic, spec, 0.3, obs, action)
    assert td["adversary_action"].shape == (*batch, n)
    torch.testing.assert_close(td["adversary_action"], expected)
    torch.testing.assert_close(td["q_min"].reshape(-1), q, rtol=1e-5, atol=1e-5)


def test_concave_quadratic_matches_dense_grid(generator):
    """For a concave critic the min over the box is at a vertex: it equals a dense-grid minimum."""
    spec = Bounded(low=torch.tensor([-1.0, 0.0]), high=torch.tensor([0.5, 2.0]))
    centre = torch.tensor([0.2, 0.7])

    class Concave(torch.nn.Module):
        def forward(self, obs, act):
            return -((act - centre - 0.1 * obs[..., :2]) ** 2).sum(-1, keepdim=True)

    critic = TensorDictModule(Concave(), ["observation", "action"], ["state_action_value"])
    alpha = 0.4
    adv = VertexAdversaryModule(critic, spec, alpha=alpha, min_value_key="q_min")
    obs, action = torch.randn(9, 3), spec.rand((9,))
    td = adv(TensorDict({"observation": obs, "action": action}, [9]))
    grid = torch.stack(
        torch.meshgrid(torch.linspace(-1.0, 0.5, 61), torch.linspace(0.0, 2.0, 81), indexing="ij"), -1
    ).reshape(-1, 2)
    for i in range(9):
        mixed = mix_actions(action[i], grid, alpha)
        q_grid = Concave()(obs[i].expand(len(grid), 3), mixed).min()
        torch.testing.assert_close(td["q_min"][i, 0], q_grid, rtol=1e-5, atol=1e-5)


def test_sign_equals_exhaustive_on_linear_critic(generator):
    n = 5
    spec = random_box(n, generator)
    w_s, w_a = torch.randn(N_OBS), torch.randn(n)

    class Linear(torch.nn.Module):
        def forward(self, obs, act):
            return (obs @ w_s + act @ w_a).unsqueeze(-1)

    critic = TensorDictModule(Linear(), ["observation", "action"], ["state_action_value"])
    td = TensorDict({"observation": torch.randn(4, 6, N_OBS), "action": spec.rand((4, 6))}, [4, 6])
    exhaustive = VertexAdversaryModule(critic, spec, 0.2, "exhaustive")(td.clone())["adversary_action"]
    sign = VertexAdversaryModule(critic, spec, 0.2, "sign")(td.clone())["adversary_action"]
    torch.testing.assert_close(sign, exhaustive)


def test_chunked_equals_unchunked(generator):
    n = 6
    spec = random_box(n, generator)
    critic = make_critic(N_OBS, n, cells=(64, 64), activation=torch.nn.ReLU)
    td = TensorDict({"observation": torch.randn(37, N_OBS), "action": spec.rand((37,))}, [37])
    full = VertexAdversaryModule(critic, spec, 0.1, min_value_key="q")(td.clone())
    # ~10 pairs per call: many vertex chunks and state chunks
    tiny = VertexAdversaryModule(critic, spec, 0.1, min_value_key="q", max_memory_mb=1e-5)
    chunked = tiny(td.clone())
    torch.testing.assert_close(chunked["adversary_action"], full["adversary_action"])
    torch.testing.assert_close(chunked["q"], full["q"])


def test_ties_break_to_lowest_vertex_index():
    spec = Bounded(low=-torch.ones(3), high=torch.ones(3))
    critic = TensorDictModule(
        lambda o, a: torch.zeros(*a.shape[:-1], 1), ["observation", "action"], ["state_action_value"]
    )
    td = TensorDict({"observation": torch.randn(4, 2), "action": torch.zeros(4, 3)}, [4])
    out = VertexAdversaryModule(critic, spec, 0.5, max_memory_mb=1e-5)(td)
    torch.testing.assert_close(out["adversary_action"], -torch.ones(4, 3))  # vertex 0 = all lows


def test_vertices_follow_spec_bounds():
    spec = Bounded(low=torch.tensor([0.0, -0.4]), high=torch.tensor([2.0, 0.4]))
    adv = VertexAdversaryModule(make_critic(N_OBS, 2), spec)
    expected = torch.tensor([[0.0, -0.4], [2.0, -0.4], [0.0, 0.4], [2.0, 0.4]])
    torch.testing.assert_close(adv.vertices(), expected)


@pytest.mark.parametrize("search", ["exhaustive", "sign"])
def test_search_builds_no_graph_into_critic(search, generator):
    spec = random_box(3, generator)
    critic = make_critic(N_OBS, 3)
    adv = VertexAdversaryModule(critic, spec, 0.1, search, min_value_key="q")
    action = spec.rand((8,)).requires_grad_(True)
    td = adv(TensorDict({"observation": torch.randn(8, N_OBS), "action": action}, [8]))
    assert not td["adversary_action"].requires_grad and not td["q"].requires_grad
    assert all(p.grad is None for p in critic.parameters())


def test_target_params_loaded_into_critic_are_searched(generator):
    spec = random_box(4, generator)
    critic = make_critic(N_OBS, 4, activation=torch.nn.ReLU)
    adv = VertexAdversaryModule(critic, spec, 0.5, min_value_key="q")
    td = TensorDict({"observation": torch.randn(16, N_OBS), "action": spec.rand((16,))}, [16])
    live = adv(td.clone())["q"]
    other = TensorDict.from_module(critic).apply(lambda p: torch.randn_like(p))
    with other.to_module(critic):
        swapped = adv(td.clone())["q"]
    assert not torch.allclose(live, swapped)
    torch.testing.assert_close(adv(td.clone())["q"], live)


def test_critic_is_registered_submodule():
    adv = VertexAdversaryModule(make_critic(N_OBS, 2), Bounded(-torch.ones(2), torch.ones(2)))
    names = [n for n, _ in adv.named_parameters()]
    assert names and all(n.startswith("critic.") for n in names)


def test_auto_switches_to_sign_above_threshold():
    spec = Bounded(-0.4 * torch.ones(17), 0.4 * torch.ones(17))
    adv = VertexAdversaryModule(make_critic(N_OBS, 17), spec, 0.1, "auto")
    assert adv.resolved_search == "sign"
    td = adv(TensorDict({"observation": torch.randn(3, N_OBS), "action": spec.rand((3,))}, [3]))
    torch.testing.assert_close(td["adversary_action"].abs(), torch.full((3, 17), 0.4))
    small = VertexAdversaryModule(make_critic(N_OBS, 3), Bounded(-torch.ones(3), torch.ones(3)), 0.1, "auto")
    assert small.resolved_search == "exhaustive"


def test_composite_spec_and_batched_spec_are_accepted():
    leaf = Bounded(-torch.ones(2, 3), torch.ones(2, 3))  # a batched env's spec: 2 sub-envs
    adv = VertexAdversaryModule(make_critic(N_OBS, 3), Composite(action=leaf, shape=(2,)))
    assert adv.action_dim == 3


# ---------------------------------------------------------------------- errors
@pytest.mark.parametrize("alpha", [-0.1, 1.5, float("nan")])
def test_alpha_out_of_range(alpha):
    with pytest.raises(ValueError, match=r"alpha=.* is outside \[0, 1\]"):
        VertexAdversaryModule(make_critic(N_OBS, 2), Bounded(-torch.ones(2), torch.ones(2)), alpha=alpha)


@pytest.mark.parametrize(
    ("spec", "error", "match"),
    [
        (Unbounded(shape=(2,)), TypeError, "must be a torchrl.data.Bounded box, got Unbounded"),
        (Categorical(4), TypeError, "Bounded box, got Categorical"),
        (Bounded(low=-torch.ones(2), high=torch.tensor([1.0, float("inf")])), ValueError, "infinite bounds"),
        (Bounded(low=0, high=4, shape=(2,), dtype=torch.int64), TypeError, "must be continuous"),
    ],
)
def test_bad_specs(spec, error, match):
    with pytest.raises(error, match=match):
        VertexAdversaryModule(make_critic(N_OBS, 2), spec)


def test_too_many_vertices_names_sign():
    spec = Bounded(-torch.ones(17), torch.ones(17))
    with pytest.raises(ValueError, match=r"131072 vertices.*search='sign'"):
        VertexAdversaryModule(make_critic(N_OBS, 17), spec, search="exhaustive")


def test_unknown_search():
    with pytest.raises(ValueError, match=r"search='grid' is not one of"):
        VertexAdversaryModule(make_critic(N_OBS, 2), Bounded(-torch.ones(2), torch.ones(2)), search="grid")


def test_missing_input_key():
    adv = VertexAdversaryModule(make_critic(N_OBS, 2), Bounded(-torch.ones(2), torch.ones(2)))
    with pytest.raises(KeyError, match=r"needs \['action'\]"):
        adv(TensorDict({"observation": torch.randn(3, N_OBS)}, [3]))


def test_action_key_not_read_by_critic():
    with pytest.raises(KeyError, match="not among the critic's in_keys"):
        VertexAdversaryModule(
            make_critic(N_OBS, 2), Bounded(-torch.ones(2), torch.ones(2)), action_key="protagonist"
        )


def test_custom_keys():
    critic = make_critic(N_OBS, 2, keys=("obs", "act"))
    adv = VertexAdversaryModule(
        critic, Bounded(-torch.ones(2), torch.ones(2)), action_key="act", adversary_action_key=("adv", "a")
    )
    td = adv(TensorDict({"obs": torch.randn(3, N_OBS), "act": torch.zeros(3, 2)}, [3]))
    assert td["adv", "a"].shape == (3, 2)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_factored_first_layer_equals_plain_forward(n, generator):
    """The exact factored path and the plain batched forward choose the same vertices and values."""
    spec = random_box(n, generator)
    critic = make_critic(
        N_OBS + 2, n, cells=(64, 32), activation=torch.nn.SiLU, keys=("action", "observation", "extra")
    )
    td = TensorDict(
        {"observation": torch.randn(40, N_OBS), "extra": torch.randn(40, 2), "action": spec.rand((40,))}, [40]
    )
    fast = VertexAdversaryModule(critic, spec, 0.2, min_value_key="q", factored=True)
    slow = VertexAdversaryModule(critic, spec, 0.2, min_value_key="q", factored=False)
    assert fast.factored and not slow.factored
    a, b = fast(td.clone()), slow(td.clone())
    torch.testing.assert_close(a["adversary_action"], b["adversary_action"])
    torch.testing.assert_close(a["q"], b["q"], rtol=1e-5, atol=1e-5)


def test_factored_needs_an_mlp_critic():
    critic = TensorDictModule(
        lambda o, a: a.sum(-1, keepdim=True), ["observation", "action"], ["state_action_value"]
    )
    with pytest.raises(ValueError, match="factored=True needs"):
        VertexAdversaryModule(critic, Bounded(-torch.ones(2), torch.ones(2)), factored=True)
    assert not VertexAdversaryModule(critic, Bounded(-torch.ones(2), torch.ones(2))).factored


@pytest.mark.parametrize("n", [1, 2, 4, 6])
@pytest.mark.parametrize("alpha", [0.1, 0.9])
def test_low_rank_relu_path_equals_brute_force(n, alpha, generator):
    """The exact rank-N + flip-correction path on ReLU critics, against the itertools brute force."""
    torch.manual_seed(10 + n)
    spec = random_box(n, generator)
    critic = make_critic(N_OBS, n, cells=(48, 24, 16), activation=torch.nn.ReLU)
    adv = VertexAdversaryModule(
        critic, spec, alpha=alpha, min_value_key="q", low_rank=True, max_memory_mb=0.01
    )
    assert adv.low_rank and adv.factored
    obs, action = torch.randn(9, N_OBS), spec.rand((9,))
    td = adv(TensorDict({"observation": obs, "action": action}, [9]))
    expected, q = brute_force(critic, spec, alpha, obs, action)
    torch.testing.assert_close(td["adversary_action"], expected)
    torch.testing.assert_close(
        td["q_min"].reshape(-1) if "q_min" in td else td["q"].reshape(-1), q, rtol=1e-5, atol=1e-5
    )


def test_low_rank_needs_a_relu_mlp():
    critic = make_critic(N_OBS, 2, activation=torch.nn.SiLU)
    with pytest.raises(ValueError, match="low_rank=True needs"):
        VertexAdversaryModule(critic, Bounded(-torch.ones(2), torch.ones(2)), low_rank=True)
    assert not VertexAdversaryModule(
        make_critic(N_OBS, 6, activation=torch.nn.SiLU), Bounded(-torch.ones(6), torch.ones(6))
    ).low_rank
    # auto: on for a ReLU critic from 128 vertices
    relu = {n: make_critic(N_OBS, n, activation=torch.nn.ReLU) for n in (6, 8)}
    assert not VertexAdversaryModule(relu[6], Bounded(-torch.ones(6), torch.ones(6))).low_rank
    assert VertexAdversaryModule(relu[8], Bounded(-torch.ones(8), torch.ones(8))).low_rank


def test_bf16_screening_with_every_vertex_rechecked_is_exact(generator):
    spec = random_box(3, generator)
    critic = make_critic(N_OBS, 3, cells=(64, 64))
    td = TensorDict({"observation": torch.randn(33, N_OBS), "action": spec.rand((33,))}, [33])
    exact = VertexAdversaryModule(critic, spec, 0.3, min_value_key="q")(td.clone())
    screened = VertexAdversaryModule(critic, spec, 0.3, min_value_key="q", screen="bf16", screen_top_k=8)(
        td.clone()
    )
    torch.testing.assert_close(screened["adversary_action"], exact["adversary_action"])
    torch.testing.assert_close(screened["q"], exact["q"])
    approx = VertexAdversaryModule(critic, spec, 0.3, screen="bf16")(td.clone())["adversary_action"]
    assert approx.shape == (33, 3) and ((approx == spec.space.low) | (approx == spec.space.high)).all()
    with pytest.raises(ValueError, match="screen='fp8'"):
        VertexAdversaryModule(critic, spec, screen="fp8")
