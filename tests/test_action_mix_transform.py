import functools

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import make_actor, make_critic
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Compose, DoubleToFloat, GymEnv, GymWrapper, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp
from torchrl.testing.mocking_classes import ContinuousActionVecMockEnv

from torchrl_robust import ActionMixTransform, VertexAdversaryModule, mix_actions


class RecordActions(gym.Wrapper):
    """Records every action the gymnasium env really receives."""

    def __init__(self, env):
        super().__init__(env)
        self.received = []

    def step(self, action):
        self.received.append(np.array(action, copy=True))
        return super().step(action)


def mixed_mock_env(alpha=0.1):
    return TransformedEnv(ContinuousActionVecMockEnv(), ActionMixTransform(alpha=alpha))


def hopper(alpha=0.1, record=False):
    base = gym.make("Hopper-v4")
    if record:
        base = RecordActions(base)
    return TransformedEnv(GymWrapper(base), Compose(DoubleToFloat(), ActionMixTransform(alpha=alpha)))


def test_base_env_executes_the_mix():
    env = hopper(alpha=0.3, record=True)
    env.set_seed(0)
    td = env.reset()
    spec = env.full_action_spec_unbatched
    actions, adversaries = [], []
    for _ in range(5):
        td["action"], td["adversary_action"] = spec["action"].rand(), spec["adversary_action"].rand()
        actions.append(td["action"].clone())
        adversaries.append(td["adversary_action"].clone())
        td = env.step(td)
        torch.testing.assert_close(td["action"], actions[-1])  # the protagonist's action is kept
        torch.testing.assert_close(
            td["next", "executed_action"], mix_actions(actions[-1], adversaries[-1], 0.3)
        )
        td = step_mdp(td)
    received = torch.as_tensor(np.stack(env.base_env._env.received), dtype=torch.float32)
    expected = torch.stack([mix_actions(a, b, 0.3) for a, b in zip(actions, adversaries)])
    torch.testing.assert_close(received, expected)


def test_random_warmup_frames_are_consistent():
    env = hopper(alpha=0.5, record=True)
    env.set_seed(1)
    critic = make_critic(11, 3)
    spec = env.full_action_spec_unbatched["action"]
    policy = TensorDictSequential(make_actor(11, spec), VertexAdversaryModule(critic, spec, 0.5))
    collector = Collector(
        env,
        policy,
        frames_per_batch=20,
        total_frames=40,
        init_random_frames=20,
        auto_register_policy_transforms=False,
    )
    batches = list(collector)
    collector.shutdown()
    data = torch.cat(batches)
    assert data.numel() == 40
    # random frames (first batch) and policy frames alike: executed = mix of the two stored actions
    torch.testing.assert_close(
        data["next", "executed_action"], mix_actions(data["action"], data["adversary_action"], 0.5)
    )
    received = torch.as_tensor(np.stack(env.base_env._env.received), dtype=torch.float32)
    torch.testing.assert_close(received, data["next", "executed_action"])
    # the random frames really were random in both actions (not zeros)
    assert data["adversary_action"][:20].abs().sum() > 0
    assert (data["adversary_action"][20:].abs() == 1).all()  # policy frames: Hopper's box is ±1, a vertex


@pytest.mark.parametrize("kind", ["single", "serial", "parallel"])
def test_check_env_specs(kind):
    if kind == "single":
        env = hopper()
    elif kind == "serial":
        env = SerialEnv(2, functools.partial(hopper, 0.2))
    else:
        env = ParallelEnv(2, functools.partial(hopper, 0.2), mp_start_method="fork")
    try:
        check_env_specs(env)
        td = env.rand_step(env.reset())
        torch.testing.assert_close(
            td["next", "executed_action"],
            mix_actions(td["action"], td["adversary_action"], 0.1 if kind == "single" else 0.2),
        )
    finally:
        env.close()


def test_transform_outside_batched_env():
    env = TransformedEnv(SerialEnv(2, ContinuousActionVecMockEnv), ActionMixTransform(alpha=0.25))
    check_env_specs(env)
    td = env.rand_step(env.reset())
    torch.testing.assert_close(
        td["next", "executed_action"], mix_actions(td["action"], td["adversary_action"], 0.25)
    )


def test_mock_env_with_gym_env_name():
    env = TransformedEnv(GymEnv("Pendulum-v1"), ActionMixTransform(alpha=0.1))
    check_env_specs(env)


def test_step_without_adversary_raises_while_mixing():
    env = mixed_mock_env(0.1)
    td = env.reset()
    td["action"] = env.full_action_spec_unbatched["action"].rand()
    with pytest.raises(KeyError, match=r"without 'adversary_action'.*alpha = 0"):
        env.step(td)


def test_alpha_zero_lets_the_protagonist_act_alone():
    env = hopper(alpha=0.1, record=True)
    env.transform[-1].alpha = 0.0
    td = env.reset()
    td["action"] = env.full_action_spec_unbatched["action"].rand()
    td = env.step(td)
    torch.testing.assert_close(td["next", "executed_action"], td["action"])
    torch.testing.assert_close(
        torch.as_tensor(env.base_env._env.received[-1], dtype=torch.float32), td["action"]
    )


def test_reset_fills_executed_action():
    env = mixed_mock_env()
    td = env.reset()
    assert (td["executed_action"] == 0).all()


@pytest.mark.parametrize("alpha", [-1e-3, 2.0])
def test_alpha_validation(alpha):
    with pytest.raises(ValueError, match="outside"):
        ActionMixTransform(alpha=alpha)
    transform = ActionMixTransform(alpha=0.1)
    with pytest.raises(ValueError, match="outside"):
        transform.alpha = alpha


def test_discrete_env_is_refused():
    from torchrl.testing.mocking_classes import DiscreteActionVecMockEnv

    env = TransformedEnv(DiscreteActionVecMockEnv(), ActionMixTransform(alpha=0.1))
    with pytest.raises(TypeError, match="Bounded box"):
        env.full_action_spec  # noqa: B018


def test_custom_keys_on_mock_env():
    env = TransformedEnv(
        ContinuousActionVecMockEnv(),
        ActionMixTransform(alpha=0.5, adversary_action_key="adv", executed_action_key=("info", "ran")),
    )
    check_env_specs(env)
    td = env.rand_step(env.reset())
    torch.testing.assert_close(td["next", "info", "ran"], mix_actions(td["action"], td["adv"], 0.5))


def test_rand_action_fills_both_keys():
    env = mixed_mock_env()
    td = env.rand_action(TensorDict({}, env.batch_size))
    assert "action" in td and "adversary_action" in td
