"""The floor: a minimal hand-written PyTorch DDPG loop with the trainer's nets, batch and optimiser.

The settings (widths, activations, LayerNorm, learning rates, batch, buffer, γ, τ, σ, reward scale) are
read from the composed config the trainer case gets, so the floor follows the defaults and any
``--override``.

No TorchRL, no tensordict: gymnasium Hopper, tensors for the replay buffer, one
gradient step per env step after a random warm-up. Used by ``train_speed.py`` to
show what the TorchRL implementation costs over the floor.
"""

from __future__ import annotations

import copy
import time

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from torchrl_robust.config import Config

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU, "elu": nn.ELU}


def _mlp(sizes, activation, out_activation=None, layer_norm=False):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            if layer_norm:
                layers.append(nn.LayerNorm(sizes[i + 1]))
            layers.append(activation())
    if out_activation is not None:
        layers.append(out_activation())
    return nn.Sequential(*layers)


class HandwrittenDDPG:
    """DDPG: actor MLP + tanh into the action box, critic ``Linear [→ LayerNorm] → act`` layers, Adam.

    Every setting is ``cfg``'s (the config the trainer case it is compared with was composed from);
    ``cells`` sets both networks' hidden widths instead of ``cfg.network``'s.
    """

    def __init__(
        self,
        env_name: str,
        cfg: Config,
        device: str = "cpu",
        compile: bool = False,
        warmup: int = 1000,
        cells: tuple[int, ...] | None = None,
    ) -> None:
        net, optim = cfg.network, cfg.optim
        self.env = gym.make(env_name)
        obs_dim = self.env.observation_space.shape[0]
        act_dim = self.env.action_space.shape[0]
        self.low = torch.as_tensor(self.env.action_space.low, device=device)
        self.high = torch.as_tensor(self.env.action_space.high, device=device)
        self.device = device
        actor_cells = list(cells or net.actor_cells)
        critic_cells = list(cells or net.critic_cells)
        self.actor = _mlp([obs_dim, *actor_cells, act_dim], ACTIVATIONS[str(net.actor_activation)], nn.Tanh)
        self.critic = _mlp(
            [obs_dim + act_dim, *critic_cells, 1],
            ACTIVATIONS[str(net.critic_activation)],
            layer_norm=net.critic_layer_norm,
        )
        self.actor, self.critic = self.actor.to(device), self.critic.to(device)
        self.actor_t, self.critic_t = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        self.opt_a = torch.optim.Adam(self.actor.parameters(), lr=optim.actor_lr)
        self.opt_c = torch.optim.Adam(
            self.critic.parameters(), lr=optim.critic_lr, weight_decay=optim.critic_weight_decay
        )
        self.batch_size, self.gamma, self.tau = optim.batch_size, optim.gamma, optim.tau
        self.sigma, self.reward_scale = cfg.exploration.sigma, cfg.env.reward_scale
        size = optim.buffer_size
        self.buf = {
            "s": torch.zeros(size, obs_dim, device=device),
            "a": torch.zeros(size, act_dim, device=device),
            "r": torch.zeros(size, 1, device=device),
            "s2": torch.zeros(size, obs_dim, device=device),
            "term": torch.zeros(size, 1, device=device),
        }
        self.n = 0
        self.rng = np.random.default_rng(0)
        self.obs, _ = self.env.reset(seed=0)
        self.update = torch.compile(self._update) if compile else self._update
        for _ in range(warmup):
            self._env_step(random=True)
        self.advance(50)  # untimed first updates (and compilation), as the trainer cases' warm-up

    def _act(self, obs):
        scaled = (self.actor(obs) + 1) / 2 * (self.high - self.low) + self.low
        return scaled

    def _env_step(self, random: bool = False) -> None:
        obs_t = torch.as_tensor(self.obs, dtype=torch.float32, device=self.device)
        if random:
            action = torch.as_tensor(self.env.action_space.sample(), device=self.device)
        else:
            with torch.no_grad():
                action = self._act(obs_t) + self.sigma * torch.randn(self.low.shape, device=self.device)
                action = action.clamp(self.low, self.high)
        nxt, reward, term, trunc, _ = self.env.step(action.cpu().numpy())
        i = self.n % len(self.buf["s"])
        self.buf["s"][i] = obs_t
        self.buf["a"][i] = action
        self.buf["r"][i] = float(reward) * self.reward_scale
        self.buf["s2"][i] = torch.as_tensor(nxt, dtype=torch.float32)
        self.buf["term"][i] = float(term)
        self.n += 1
        self.obs = nxt if not (term or trunc) else self.env.reset()[0]

    def _update(self, s, a, r, s2, term):
        with torch.no_grad():
            q_next = self.critic_t(torch.cat([s2, self._act_t(s2)], -1))
            target = r + self.gamma * (1 - term) * q_next
        loss_c = (self.critic(torch.cat([s, a], -1)) - target).pow(2).mean()
        self.opt_c.zero_grad(set_to_none=True)
        loss_c.backward()
        self.opt_c.step()
        loss_a = -self.critic(torch.cat([s, self._act(s)], -1)).mean()
        self.opt_a.zero_grad(set_to_none=True)
        loss_a.backward()
        self.opt_a.step()
        with torch.no_grad():
            for net, tgt in ((self.actor, self.actor_t), (self.critic, self.critic_t)):
                for p, pt in zip(net.parameters(), tgt.parameters()):
                    pt.lerp_(p, self.tau)

    def _act_t(self, obs):
        return (self.actor_t(obs) + 1) / 2 * (self.high - self.low) + self.low

    def advance(self, frames: int) -> tuple[float, float]:
        """``frames`` env steps with one gradient step each; returns (seconds, update seconds)."""
        start, update = time.perf_counter(), 0.0
        for _ in range(frames):
            self._env_step()
            t = time.perf_counter()
            idx = torch.as_tensor(
                self.rng.integers(0, min(self.n, len(self.buf["s"])), self.batch_size), device=self.device
            )
            self.update(*(self.buf[k][idx] for k in ("s", "a", "r", "s2", "term")))
            update += time.perf_counter() - t
        return time.perf_counter() - start, update

    def close(self) -> None:
        self.env.close()
