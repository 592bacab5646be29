import gymnasium as gym
import numpy as np
import pytest
import torch
from torchrl.envs import GymEnv, GymWrapper, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_robust import MujocoPerturbation, set_mujoco_scales
from torchrl_robust.envs import MujocoParams


def _trajectory(env, steps=60, seed=0):
    """Observations under a fixed action sequence from a fixed seed."""
    env.set_seed(seed)
    td = env.reset()
    actions = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, (steps, 3)).astype(np.float32))
    obs = []
    for a in actions:
        td["action"] = a
        td = env.step(td)
        obs.append(td["next", "observation"].clone())
        td = td["next"]
        if td["done"].any():
            break
    return torch.stack(obs)


def _hopper(**scales):
    return TransformedEnv(GymEnv("Hopper-v4"), MujocoPerturbation(**scales))


@pytest.mark.parametrize(
    "scales", [{"mass_scale": 1.5}, {"friction_scale": 0.5}, {"mass_scale": 0.5, "scale_inertia": True}]
)
def test_parameters_reach_the_simulator(scales):
    nominal = _trajectory(_hopper())
    perturbed = _trajectory(_hopper(**scales))
    n = min(len(nominal), len(perturbed))
    assert not torch.allclose(nominal[:n], perturbed[:n])


def test_friction_of_all_geoms_changes_hopper_at_half():
    nominal, half = _trajectory(_hopper(), steps=150), _trajectory(_hopper(friction_scale=0.5), steps=150)
    n = min(len(nominal), len(half))
    assert (nominal[:n] - half[:n]).abs().max() > 1e-3


def test_floor_friction_alone_below_two_does_nothing():
    """Contact friction is the max of the two geoms: the foot's 2.0 wins against floor × 1.5."""
    nominal = _trajectory(_hopper(), steps=150)
    floor = _trajectory(_hopper(friction_scale=1.5, geoms=["floor"]), steps=150)
    n = min(len(nominal), len(floor))
    torch.testing.assert_close(nominal[:n], floor[:n])


def test_restore_exactly_and_never_compound():
    env = _hopper(mass_scale=1.7, friction_scale=0.3, scale_inertia=True)
    params = env.transform.params
    for _ in range(5):
        env.reset()
    np.testing.assert_array_equal(params.model.body_mass, params.nominal_mass * 1.7)
    np.testing.assert_array_equal(params.model.geom_friction, params.nominal_friction * 0.3)
    env.transform.set_scales()
    env.reset()
    np.testing.assert_array_equal(params.model.body_mass, params.nominal_mass)
    np.testing.assert_array_equal(params.model.body_inertia, params.nominal_inertia)
    np.testing.assert_array_equal(params.model.geom_friction, params.nominal_friction)
    # and the nominal trajectory is back, bit for bit
    torch.testing.assert_close(_trajectory(env), _trajectory(_hopper()), rtol=0, atol=0)


def test_named_bodies_only():
    env = _hopper(mass_scale=2.0, bodies=["torso", "foot"])
    p = env.transform.params
    ratio = p.model.body_mass[1:] / p.nominal_mass[1:]
    np.testing.assert_allclose(ratio, [2.0, 1.0, 1.0, 2.0])


def test_through_gymnasium_wrappers():
    wrapped = gym.wrappers.ClipAction(gym.wrappers.RecordEpisodeStatistics(gym.make("Hopper-v4")))
    env = TransformedEnv(GymWrapper(wrapped), MujocoPerturbation(mass_scale=0.5))
    env.reset()
    assert env.transform.params.model.body_mass[1] == pytest.approx(
        env.transform.params.nominal_mass[1] * 0.5
    )


def test_change_per_episode_in_serial_env():
    env = SerialEnv(2, _hopper)
    env.reset()
    assert set_mujoco_scales(env, mass_scale=1.3) == 2
    env.reset()
    for sub in env._envs:
        p = sub.transform.params
        np.testing.assert_allclose(p.model.body_mass, p.nominal_mass * 1.3)
    env.close()


def _batched_trajectory(env, steps=40):
    env.set_seed(0)
    td = env.reset()
    obs = []
    for _ in range(steps):
        td["action"] = torch.full((2, 3), 0.5)
        td = env.step(td)
        obs.append(td["next", "observation"].clone())
        td = td["next"]
    return torch.stack(obs)


def test_inside_parallel_env_and_changed_per_episode():
    env = ParallelEnv(2, _hopper, mp_start_method="fork")
    try:
        check_env_specs(env)
        nominal = _batched_trajectory(env)
        assert set_mujoco_scales(env, mass_scale=1.8) == 2
        heavy = _batched_trajectory(env)
        assert not torch.allclose(nominal, heavy)
        set_mujoco_scales(env)
        torch.testing.assert_close(_batched_trajectory(env), nominal, rtol=0, atol=0)
    finally:
        env.close()


def test_errors():
    with pytest.raises(TypeError, match="not a MuJoCo env"):
        TransformedEnv(GymEnv("Pendulum-v1"), MujocoPerturbation(mass_scale=1.1))
    with pytest.raises(KeyError, match=r"unknown body name\(s\) \['tail'\]"):
        _hopper(mass_scale=1.1, bodies=["tail"])
    with pytest.raises(KeyError, match="unknown geom name"):
        _hopper(friction_scale=1.1, geoms=["ice"])
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="must be a positive factor"):
            MujocoPerturbation(mass_scale=bad)
    with pytest.raises(LookupError, match="no MujocoPerturbation"):
        set_mujoco_scales(GymEnv("Hopper-v4"), mass_scale=1.0)
    with pytest.raises(TypeError, match="not a MuJoCo env"):
        MujocoParams(gym.make("Pendulum-v1"))


def test_every_model_of_a_sync_vector_env():
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    vec = SyncVectorEnv([lambda: gym.make("Hopper-v4")] * 3, autoreset_mode=AutoresetMode.SAME_STEP)
    env = TransformedEnv(GymWrapper(vec), MujocoPerturbation(mass_scale=1.5))
    assert env.batch_size == (3,)
    check_env_specs(env)
    set_mujoco_scales(env, mass_scale=0.5, friction_scale=2.0)
    models = [sub.unwrapped.model for sub in vec.envs]
    assert len({id(m) for m in models}) == 3
    # GymWrapper puts TorchRL's VecGymEnvTransform (auto-reset bookkeeping) first
    perturbation = env.transform[-1]
    assert [p.model for p in perturbation.all_params] == models
    nominal = perturbation.params.nominal_mass
    for model in models:
        np.testing.assert_allclose(model.body_mass, nominal * 0.5)
    perturbation.set_scales()
    for model in models:
        np.testing.assert_array_equal(model.body_mass, nominal)


def test_async_vector_env_is_refused_with_the_fix():
    from gymnasium.vector import AsyncVectorEnv, AutoresetMode

    vec = AsyncVectorEnv([lambda: gym.make("Hopper-v4")] * 2, autoreset_mode=AutoresetMode.SAME_STEP)
    try:
        with pytest.raises(TypeError, match="SyncVectorEnv"):
            TransformedEnv(GymWrapper(vec), MujocoPerturbation(mass_scale=1.5))
    finally:
        vec.close()
