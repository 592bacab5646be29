"""What a TorchRL user meets first: unclipped exploration, a loss's own critic copies, the executed key."""

import itertools
import re

import pytest
import torch
from conftest import make_actor, make_critic
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import Bounded
from torchrl.envs import Compose, DoubleToFloat, GymEnv, InitTracker, TransformedEnv
from torchrl.modules import (
    MLP,
    AdditiveGaussianModule,
    OrnsteinUhlenbeckProcessModule,
    ProbabilisticActor,
    TanhNormal,
    ValueOperator,
)
from torchrl.objectives import SACLoss, TD3Loss

from torchrl_robust import (
    ActionMixTransform,
    LossCritic,
    RobustDDPGLoss,
    RobustTD3Loss,
    VertexAdversaryModule,
    mix_actions,
)

ALPHA = 0.1


def _exploration(kind: str, spec):
    # TorchRL's own defaults in its sota scripts: no projection back into the box
    if kind == "ou":
        return OrnsteinUhlenbeckProcessModule(spec=spec, sigma=2.0, theta=0.0, safe=False)
    return AdditiveGaussianModule(spec=spec, sigma_init=1.0, sigma_end=1.0, safe=False)


@pytest.mark.parametrize("kind", ["ou", "gaussian"])
def test_unclipped_exploration_in_a_real_collector_runs_the_mix_the_search_scored(kind):
    """OU / Gaussian at safe=False step out of the box; the search and the mix clip as the env does."""
    torch.manual_seed(0)
    # InitTracker: OU resets its state at episode starts
    env = TransformedEnv(
        GymEnv("Hopper-v4"), Compose(DoubleToFloat(), InitTracker(), ActionMixTransform(alpha=ALPHA))
    )
    spec = env.full_action_spec_unbatched["action"]
    n_obs = env.observation_spec["observation"].shape[-1]
    actor = make_actor(n_obs, spec)
    critic = make_critic(n_obs, spec.shape[-1])
    vertex = VertexAdversaryModule(critic, spec, alpha=ALPHA)
    policy = TensorDictSequential(actor, _exploration(kind, spec), vertex)
    collector = Collector(env, policy, frames_per_batch=64, total_frames=64)
    data = next(iter(collector))
    collector.shutdown()
    low, high = spec.space.low, spec.space.high
    action, adversary = data["action"], data["adversary_action"]
    outside = ((action < low) | (action > high)).any()
    # TorchRL 0.15's AdditiveGaussianModule projects onto the spec whatever `safe` says; its OU
    # module at safe=False does not. If either changes, this says so.
    assert bool(outside) == (kind == "ou")
    clipped = action.clamp(low, high)
    executed = data["next", "executed_action"]
    torch.testing.assert_close(executed, mix_actions(clipped, adversary, ALPHA))
    assert ((executed >= low) & (executed <= high)).all()
    # the adversary is the worst vertex for the clipped action: by-hand enumeration
    vertices = torch.tensor(list(itertools.product(*zip(low.tolist(), high.tolist()))))
    obs = data["observation"]
    q = torch.stack(
        [critic(TensorDict({"observation": obs, "action": mix_actions(clipped, v, ALPHA)}, obs.shape[:1]))[
            "state_action_value"
        ].squeeze(-1) for v in vertices],
        -1,
    )  # fmt: skip
    best = vertices[q.argmin(-1)]
    torch.testing.assert_close(adversary, best)
    # the loss trains the critic on the executed (clipped) mix
    loss = RobustDDPGLoss(actor, critic, adversary=vertex, alpha=ALPHA)
    torch.testing.assert_close(loss.executed_action(data), executed)
    # the strict option still refuses
    if outside:
        strict = VertexAdversaryModule(critic, spec, alpha=ALPHA, out_of_box="error")
        with pytest.raises(ValueError, match=r"outside the action box .*out_of_box='clip'"):
            strict(data.select("observation", "action").clone())


def test_out_of_box_option_is_checked():
    spec = Bounded(-torch.ones(2), torch.ones(2))
    with pytest.raises(ValueError, match="out_of_box='wrap' is not one of"):
        VertexAdversaryModule(make_critic(3, 2), spec, 0.1, out_of_box="wrap")


def test_the_root_executed_action_is_the_previous_step_and_the_losses_refuse_it():
    env = TransformedEnv(GymEnv("Hopper-v4"), Compose(DoubleToFloat(), ActionMixTransform(alpha=0.0)))
    spec = env.full_action_spec_unbatched["action"]
    data = env.rollout(5, lambda td: td.set("action", spec.rand()))
    # the trap: a frame's root key holds the action of the frame before (zeros after the reset)
    torch.testing.assert_close(data["executed_action"][1:], data["next", "executed_action"][:-1])
    assert not data["executed_action"][0].any()
    n_obs = env.observation_spec["observation"].shape[-1]
    actor, critic = make_actor(n_obs, spec), make_critic(n_obs, spec.shape[-1])
    losses = [
        RobustDDPGLoss(actor, critic),
        RobustTD3Loss(actor, critic, action_spec=spec),
    ]
    for loss in losses:
        with pytest.raises(ValueError, match=r"executed_action='executed_action' is the root key.*previous"):
            loss.set_keys(executed_action="executed_action")
        with pytest.raises(ValueError, match="root key"):
            loss.set_keys(executed_action=("stats", "executed_action"))
        loss.set_keys(executed_action=("next", "executed_action"))  # the default, accepted
        loss.set_keys(executed_action=None)  # reset to the default
        assert loss.tensor_keys.executed_action == ("next", "executed_action")


def _sac(n_obs: int, spec: Bounded):
    net = TensorDictModule(
        torch.nn.Sequential(
            MLP(in_features=n_obs, out_features=2 * spec.shape[-1], num_cells=[16]), NormalParamExtractor()
        ),
        ["observation"],
        ["loc", "scale"],
    )  # fmt: skip
    actor = ProbabilisticActor(net, in_keys=["loc", "scale"], spec=spec, distribution_class=TanhNormal)
    qvalue = ValueOperator(
        MLP(in_features=n_obs + spec.shape[-1], out_features=1, num_cells=[16]), ["observation", "action"]
    )
    return SACLoss(actor, qvalue, num_qvalue_nets=2, action_spec=spec), qvalue


def _by_hand(loss, qvalue, spec, obs, action, critics):
    """min over the loss's chosen critics and over the vertices, each critic loaded by hand."""
    low, high = spec.space.low.tolist(), spec.space.high.tolist()
    values = []
    for v in itertools.product(*zip(low, high)):
        mixed = mix_actions(action, torch.tensor(v), ALPHA)
        per_critic = []
        for i in critics:
            with loss.qvalue_network_params[i].to_module(qvalue):
                td = TensorDict({"observation": obs, "action": mixed}, obs.shape[:1])
                per_critic.append(qvalue(td)["state_action_value"].squeeze(-1))
        values.append(torch.stack(per_critic).min(0).values)
    values = torch.stack(values, -1)
    vertices = torch.tensor(list(itertools.product(*zip(low, high))))
    return vertices[values.argmin(-1)], values.min(-1).values


@torch.no_grad()
def _train_step(loss, seed: int, n_obs: int, spec) -> None:
    # stands in for an optimiser step: the loss's parameters move, the module's do not
    g = torch.Generator().manual_seed(seed)
    for p in loss.qvalue_network_params.values(True, True):
        p.add_(0.5 * torch.randn(p.shape, generator=g))


def test_sac_loss_keeps_its_own_critics_and_the_vertex_search_reads_them():
    torch.manual_seed(0)
    n_obs, spec = 4, Bounded(-torch.ones(3), 2 * torch.ones(3))
    loss, qvalue = _sac(n_obs, spec)
    # the trap, reproduced: the module passed to SACLoss is not the trained Q1
    q1 = loss.qvalue_network_params[0]
    assert not torch.equal(q1["module", "0", "weight"], qvalue.module[0].weight)
    _train_step(loss, 1, n_obs, spec)
    obs, action = torch.randn(16, n_obs), spec.rand((16,))
    td = TensorDict({"observation": obs, "action": action}, [16])
    for reduce, critics in (("min", [0, 1]), ("first", [0]), (1, [1])):
        adversary = VertexAdversaryModule.from_loss(loss, spec, ALPHA, reduce=reduce, min_value_key="q")
        out = adversary(td.clone())
        expected, q = _by_hand(loss, qvalue, spec, obs, action, critics)
        torch.testing.assert_close(out["adversary_action"], expected)
        torch.testing.assert_close(out["q"].squeeze(-1), q)
        # the sign search differentiates the loss's critic too, without touching its gradients
        VertexAdversaryModule.from_loss(loss, spec, ALPHA, "sign", reduce=reduce)(td.clone())
        assert all(p.grad is None for p in loss.qvalue_network_params.values(True, True))
    # a later training step is followed: the module reads the loss at every call
    adversary = VertexAdversaryModule.from_loss(loss, spec, ALPHA, min_value_key="q")
    _train_step(loss, 2, n_obs, spec)
    expected, q = _by_hand(loss, qvalue, spec, obs, action, [0, 1])
    torch.testing.assert_close(adversary(td.clone())["q"].squeeze(-1), q)
    # the untrained module gives other values: what the search used to read silently
    naive = VertexAdversaryModule(qvalue, spec, ALPHA, min_value_key="q")(td.clone())["q"].squeeze(-1)
    assert not torch.allclose(naive, q)


def test_loss_critic_on_td3_targets_and_bad_input():
    spec = Bounded(-torch.ones(2), torch.ones(2))
    actor, critic = make_actor(3, spec), make_critic(3, 2)
    loss = TD3Loss(actor, critic, action_spec=spec)
    target = LossCritic(loss, target=True, reduce="first")
    td = TensorDict({"observation": torch.randn(5, 3), "action": spec.rand((5,))}, [5])
    with loss.target_qvalue_network_params[0].to_module(critic):
        expected = critic(td.clone())["state_action_value"]
    torch.testing.assert_close(target(td.clone())["state_action_value"], expected)
    assert LossCritic(loss).state_dict() == {}  # the loss owns the parameters; checkpoint the loss
    with pytest.raises(ValueError, match="reduce=2 is not a critic index: the loss has 2"):
        LossCritic(loss, reduce=2)
    with pytest.raises(TypeError, match="holds no critic"):
        LossCritic(torch.nn.Linear(2, 2))


def test_a_run_says_what_it_does_in_run_log_and_a_rerun_says_already_complete(tmp_path):
    """Start line, learning-phase ETA, wandb's sync command and the closing line, through logging."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from conftest import tiny_run

    root = Path(__file__).resolve().parents[1]
    run_dir = tmp_path / "run"
    cmd = [
        sys.executable, str(root / "run.py"), *tiny_run(frames=800, random_frames=200), "algo=ddpg",
        "logger=wandb", "logger.mode=offline", f"hydra.run.dir={run_dir}",
    ]  # fmt: skip
    env = {**os.environ, "WANDB_MODE": "offline", "WANDB_SILENT": "true"}
    first = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-3000:]
    log = (run_dir / "run.log").read_text()
    assert "training DDPG on Hopper-v4 (alpha 0.1, seed 0): 800 frames, the first 200 uniform-random" in log
    assert "new run: no checkpoint to resume from" in log
    assert "learning at " in log and " s / 1k frames: about " in log and "for the remaining" in log
    assert "wandb sync --id " in log and "offline-run-*" in log
    closing = [line for line in log.splitlines() if "complete: ddpg on Hopper-v4" in line]
    assert closing and "already" not in closing[0] and ", 800 frames, eval return " in closing[0]
    assert re.search(r"eval return -?\d+\.\d, Q/MC (-?\d+\.\d\d|n/a), \d+\.\d\d s / 1k steps", closing[0])
    result = (run_dir / "result.json").read_text()
    assert "NaN" not in result and "Infinity" not in result
    second = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "already complete: ddpg on Hopper-v4" in (run_dir / "run.log").read_text() + second.stdout


def test_resume_is_announced(tmp_path, caplog):
    import logging

    from conftest import tiny_run

    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers import train

    cfg = compose_config([*tiny_run(frames=1000, random_frames=200, checkpoint_every=500), "logger=none"])
    train(cfg, tmp_path)
    (tmp_path / "result.json").unlink()
    final = max((tmp_path / "checkpoints").glob("checkpoint-*1000"))
    import shutil

    shutil.rmtree(final)  # as if killed before the final checkpoint: resume from frame 500
    with caplog.at_level(logging.INFO, logger="torchrl_robust"):
        train(cfg, tmp_path)
    assert re.search(r"resumed from checkpoint-0*500 \(500 frames,", caplog.text), caplog.text
    assert "transitions in the replay buffer" in caplog.text


def test_a_signal_during_the_final_evaluation_ends_with_interrupted_and_the_rerun_finishes(
    tmp_path, monkeypatch
):
    import json
    import os
    import signal

    from conftest import tiny_run

    from torchrl_robust.config import compose_config
    from torchrl_robust.trainers import train
    from torchrl_robust.trainers.trainer import Trainer

    cfg = compose_config([*tiny_run(frames=600, random_frames=200), "logger=csv"])
    original = Trainer.run_evaluation

    def signalled(self):
        out = original(self)
        if self.state.frames >= self.cfg.train.total_frames:
            os.kill(os.getpid(), signal.SIGTERM)  # Ctrl-C while the final episodes run
        return out

    monkeypatch.setattr(Trainer, "run_evaluation", signalled)
    first = train(cfg, tmp_path)
    assert first["status"] == "interrupted" and not (tmp_path / "result.json").exists()
    monkeypatch.setattr(Trainer, "run_evaluation", original)
    rows = (tmp_path / "metrics.csv").read_text()
    second = train(cfg, tmp_path)
    assert second["status"] == "complete" and second["final_eval_return"] == first["final_eval_return"]
    assert (tmp_path / "metrics.csv").read_text() == rows  # no second final evaluation
    assert json.loads((tmp_path / "result.json").read_text())["status"] == "complete"


# ---------------------------------------------------------------- log noise the user cannot act on
_NOISE = (
    "info_dict_reader does not have specs",
    "check_env_specs succeeded",
    "Nested TransformedEnvs",
    "settotalmass",
)


def test_building_the_projects_envs_prints_no_notice_about_torchrl_or_mujoco_internals(capfd, monkeypatch):
    """A seed-stacked HalfCheetah env (vector env: TorchRL's info reader and nesting; MuJoCo's XML)."""
    import logging
    import warnings

    import torchrl.envs.transforms._base as transforms_base

    from torchrl_robust.config import EnvConfig
    from torchrl_robust.trainers.factories import make_env

    # TorchRL warns about nesting once per process: let it warn here, whatever ran before
    monkeypatch.setattr(transforms_base, "_AUTO_UNWRAP_WARNING_EMITTED", False)
    monkeypatch.setattr("torchrl._utils.RL_WARNINGS", True)
    logged: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda record: logged.append(record.getMessage())
    torchrl_logger = logging.getLogger("torchrl")
    torchrl_logger.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            env = make_env(EnvConfig(name="HalfCheetah-v5"), 0.1, num_envs=2)
            env.rollout(3)
    finally:
        torchrl_logger.removeHandler(handler)
    out, err = capfd.readouterr()
    said = "\n".join([out, err, *logged, *(str(w.message) for w in caught)])
    assert not [n for n in _NOISE if n in said], said
    assert env.batch_size == (2,)


def test_other_mujoco_warnings_still_reach_the_user_and_the_handler_is_restored(capfd):
    import mujoco

    from torchrl_robust.envs.quiet import quiet_env_construction

    before = mujoco.get_mju_user_warning()
    with quiet_env_construction():
        handler = mujoco.get_mju_user_warning()
        handler("compiler attribute 'settotalmass' is deprecated and will be removed")
        handler("Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable.")
    assert mujoco.get_mju_user_warning() is before
    err = capfd.readouterr().err
    assert "WARNING: Nan, Inf or huge value in QACC" in err
    assert "settotalmass" not in err


def test_torchrl_warns_about_init_tracker_for_any_policy_unless_the_collector_is_told():
    """Why the README's and the tutorial's Collector pass ``auto_register_policy_transforms=False``.

    TorchRL 0.15's ``Collector`` warns (FutureWarning) for every policy whenever the env has no
    ``InitTracker``, ours or not; the project's modules need no env transform, so ``False``
    (never modify the env) is the accurate answer. If TorchRL stops warning, this says so.
    """
    import warnings

    env = TransformedEnv(GymEnv("Hopper-v4"), Compose(DoubleToFloat(), ActionMixTransform(alpha=ALPHA)))
    spec = env.full_action_spec_unbatched["action"]
    n_obs = env.observation_spec["observation"].shape[-1]
    policy = TensorDictSequential(
        make_actor(n_obs, spec), VertexAdversaryModule(make_critic(n_obs, spec.shape[-1]), spec, alpha=ALPHA)
    )
    for flag in (None, False):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            collector = Collector(
                env, policy, frames_per_batch=8, total_frames=8, auto_register_policy_transforms=flag
            )
            collector.shutdown()
        told = [w for w in caught if w.category is FutureWarning and "InitTracker" in str(w.message)]
        assert bool(told) == (flag is None), [str(w.message) for w in caught]
