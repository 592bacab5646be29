"""The critic's calibration and the attack's realised strength, measured at every evaluation."""

import math

import numpy as np
import pytest
import torch
from conftest import tiny_run

from torchrl_robust.config import compose_config
from torchrl_robust.trainers.evaluation import Episode, attack_drop, critic_calibration, discounted_returns
from torchrl_robust.trainers.trainer import Trainer


def test_discounted_returns_match_the_definition():
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=50)
    g = discounted_returns(rewards, 0.9)
    for t in (0, 17, 49):
        assert g[t] == pytest.approx(sum(0.9**k * r for k, r in enumerate(rewards[t:])))


def test_calibration_counts_only_states_whose_return_is_known():
    gamma, n, scale = 0.9, 100, 0.5
    horizon = math.ceil(math.log(0.01) / math.log(gamma))  # 44
    rewards = np.ones(n)
    value = scale / (1 - gamma)  # the true value of a state that keeps earning 1 (x 0.5) forever
    truncated = Episode(float(n), n, False, rewards, q=np.full(n, value))  # a perfect critic, time-limit cut
    c = critic_calibration([truncated], gamma=gamma, reward_scale=scale)
    assert c["states"] == n - horizon
    assert 1 <= c["q_bias_ratio"] <= 1 / (1 - 0.01) and c["q_bias"] == pytest.approx(0, abs=0.01 * value)
    # counting the last 44 states would call this perfect critic a 10% overestimator
    g_all = discounted_returns(rewards * scale, gamma)
    assert value / g_all.mean() > 1.09
    fell = Episode(float(n), n, True, rewards, q=2 * g_all)  # 2x too high on an episode that terminated
    both = critic_calibration([truncated, fell], gamma=gamma, reward_scale=scale)
    assert both["states"] == 2 * n - horizon  # every state of a terminated episode counts
    g_kept = discounted_returns(rewards * scale, gamma)[: n - horizon]
    assert both["q_mean"] == pytest.approx((value * (n - horizon) + 2 * g_all.sum()) / both["states"])
    assert both["mc_return"] == pytest.approx((g_kept.sum() + g_all.sum()) / both["states"])


def test_attack_drop_is_paired_and_has_an_interval():
    mk = lambda r: Episode(r, 1, False, np.array([r]))  # noqa: E731
    nominal, attacked = [mk(x) for x in (10.0, 20.0, 30.0)], [mk(x) for x in (9.0, 18.0, 27.0)]
    d = attack_drop(nominal, attacked)
    assert d["attack_drop"] == pytest.approx(2.0)
    assert d["attack_drop_ci_low"] < 2.0 < d["attack_drop_ci_high"]
    # the unpaired spread (10 to 30) would swamp a drop of 1-3: the pairing is what makes it visible
    assert d["attack_drop_ci_high"] - d["attack_drop_ci_low"] < 10
    with pytest.raises(ValueError, match="paired"):
        attack_drop(nominal, attacked[:2])


@pytest.fixture(scope="module")
def trainer(tmp_path_factory):
    overrides = ["logger=none", "algo=ddpg", "alpha=0.2", "train.eval_episodes=3",
                 "env.max_episode_steps=100",
                 "optim.gamma=0.9"]  # fmt: skip
    cfg = compose_config([*tiny_run(env="Pendulum-v1", cells=(8,)), *overrides])
    return Trainer(cfg, tmp_path_factory.mktemp("run"))


def test_evaluation_reports_calibration_and_a_paired_attack(trainer):
    first = trainer.run_evaluation()
    for key in ("eval/q_bias", "eval/q_bias_ratio", "eval/q_mean", "eval/mc_return", "eval/attack_drop",
                "eval/attack_drop_ci_low", "eval/return_vertex_adversary"):  # fmt: skip
        assert key in first and math.isfinite(first[key]), key
    # the same seeds every time: a deterministic policy gives the same numbers
    assert trainer.run_evaluation() == pytest.approx(first)
    assert first["eval/q_bias"] == pytest.approx(first["eval/q_mean"] - first["eval/mc_return"])
    assert first["eval/attack_drop"] == pytest.approx(
        first["eval/return"] - first["eval/return_vertex_adversary"]
    )


def test_calibration_uses_the_run_critic_in_update_units(trainer):
    """A critic that outputs a constant c has q_mean == c, whatever the states."""
    critic = trainer.agent.critic
    saved = {k: v.clone() for k, v in critic.state_dict().items()}
    try:
        with torch.no_grad():
            for p in critic.parameters():
                p.zero_()
            critic.module[-1].bias.fill_(0.25)
        m = trainer.run_evaluation()
        assert m["eval/q_mean"] == pytest.approx(0.25)
        # in the update's units: the env's rewards times reward_scale
        scale = trainer.cfg.env.reward_scale  # Pendulum's rewards are in [-16.3, 0]
        assert -16.3 * scale / (1 - 0.9) < m["eval/mc_return"] < 0
    finally:
        critic.load_state_dict(saved)
