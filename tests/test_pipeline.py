"""A plain TorchRL pipeline, no Hydra: the components slot into Collector + replay buffer + SoftUpdate."""

import torch
from conftest import make_actor, make_critic
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, DoubleToFloat, GymEnv, TransformedEnv
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate

from torchrl_robust import ActionMixTransform, ARDDPGAdversaryLoss, RobustDDPGLoss, VertexAdversaryModule


def _hopper(alpha):
    return TransformedEnv(GymEnv("Hopper-v4"), Compose(DoubleToFloat(), ActionMixTransform(alpha=alpha)))


def _train(env, policy, loss, optimisers, updates_per_batch=10, extra_loss=None):
    collector = Collector(
        env,
        policy,
        frames_per_batch=50,
        total_frames=1000,
        init_random_frames=100,
        auto_register_policy_transforms=False,
    )
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(2000), batch_size=64)
    updater = SoftUpdate(loss, tau=0.01)
    losses, n_updates = [], 0
    for data in collector:
        buffer.extend(data.reshape(-1))
        if len(buffer) < 100:
            continue
        for _ in range(updates_per_batch):
            sample = buffer.sample()
            out = loss(sample)
            total = out["loss_value"] + out["loss_actor"]
            if extra_loss is not None:
                total = total + extra_loss(sample)["loss_adversary"]
            for opt in optimisers:
                opt.zero_grad()
            total.backward()
            for opt in optimisers:
                opt.step()
            updater.step()
            losses.append(out["loss_value"].item())
            n_updates += 1
    collector.shutdown()
    return losses, n_updates


def test_ear_ddpg_pipeline_on_hopper():
    torch.manual_seed(0)
    env = _hopper(0.1)
    env.set_seed(0)
    spec = env.full_action_spec_unbatched["action"]
    actor, critic = make_actor(11, spec, cells=(64, 64)), make_critic(11, 3, cells=(64, 64))
    adversary = VertexAdversaryModule(critic, spec, alpha=0.1)
    policy = TensorDictSequential(
        actor, AdditiveGaussianModule(spec, sigma_init=0.1, sigma_end=0.1), adversary
    )
    loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.1, delay_actor=True)
    loss.make_value_estimator(gamma=0.99)
    opts = [torch.optim.Adam(actor.parameters(), 1e-4), torch.optim.Adam(critic.parameters(), 1e-3)]
    before = [p.clone() for p in actor.parameters()]
    losses, n_updates = _train(env, policy, loss, opts)
    assert n_updates >= 180
    assert all(torch.isfinite(torch.tensor(losses)))
    assert any(not torch.equal(a, b) for a, b in zip(before, actor.parameters()))


def test_ar_ddpg_pipeline_on_hopper():
    torch.manual_seed(1)
    env = _hopper(0.1)
    env.set_seed(1)
    spec = env.full_action_spec_unbatched["action"]
    actor, critic = make_actor(11, spec, cells=(64, 64)), make_critic(11, 3, cells=(64, 64))
    adversary = make_actor(11, spec, out_key="adversary_action", cells=(64, 64))
    policy = TensorDictSequential(actor, adversary)
    loss = RobustDDPGLoss(actor, critic, adversary=adversary, alpha=0.1)
    adversary_loss = ARDDPGAdversaryLoss(actor, critic, adversary, alpha=0.1)
    opts = [torch.optim.Adam(m.parameters(), 1e-4) for m in (actor, critic, adversary)]
    before = [p.clone() for p in adversary.parameters()]
    losses, n_updates = _train(env, policy, loss, opts, extra_loss=adversary_loss)
    assert n_updates >= 180 and all(torch.isfinite(torch.tensor(losses)))
    assert any(not torch.equal(a, b) for a, b in zip(before, adversary.parameters()))
