import json
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from torchrl_robust.config import Config, compose_config, register_configs, to_config, validate_config
from torchrl_robust.trainers.trainer import training_alpha

CONF = str(Path(__file__).resolve().parents[1] / "conf")
ALGOS = ["ddpg", "ar_ddpg", "ear_ddpg"]
# every shipped env config (v4 and v5 MuJoCo envs, Pendulum)
ENVS = sorted(p.stem for p in (Path(CONF) / "env").glob("*.yaml"))

register_configs()


def _compose(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("env", ENVS)
def test_every_algo_env_composes(algo, env):
    overrides = [f"algo={algo}", f"env={env}"]
    if env.startswith("Humanoid") and algo == "ear_ddpg":
        overrides.append("algo.search=auto")
    cfg = _compose(*overrides)
    assert cfg.algo.name == algo and cfg.env.name == env
    typed = to_config(cfg)
    assert isinstance(typed, Config)
    validate_config(typed)


def test_defaults_are_shared_across_algorithms():
    """Only the algo group differs: networks, optimisers, buffer, exploration and budget are equal."""
    cfgs = [OmegaConf.to_container(_compose(f"algo={a}")) for a in ALGOS]
    for key in ("network", "optim", "exploration", "train", "env"):
        assert cfgs[0][key] == cfgs[1][key] == cfgs[2][key], key


def test_defaults_are_the_field_settings_the_reference_parity_benchmark_ran():
    """run.py's defaults are what benchmarks/reference_parity.py puts the project's trainer at (CleanRL's)."""
    sys.path.insert(0, str(Path(CONF).parent / "benchmarks"))
    try:
        from reference_parity import project_overrides
    finally:
        sys.path.pop(0)
    for algo in ("ddpg", "td3"):
        default = OmegaConf.to_container(_compose(f"algo={algo}"))
        field = OmegaConf.to_container(_compose(*project_overrides(algo, seed=0, frames=1_000_000)))
        for key in ("network", "optim", "exploration", "env", "algo"):
            assert default[key] == field[key], (algo, key)
        run_keys = ("total_frames", "eval_every", "eval_episodes", "eval_adversary")
        assert {k: v for k, v in default["train"].items() if k not in run_keys} == {
            k: v for k, v in field["train"].items() if k not in run_keys
        }, algo


@pytest.mark.parametrize("algo", ["ddpg", "ear_ddpg", "ar_ddpg", "td3", "ear_td3", "sac"])
def test_defaults_v2_preset_is_every_earlier_default(algo):
    """+preset=defaults_v2 rebuilds the recorded studies: the defaults of until 2026-12-21, value by value."""
    cfg = to_config(_compose(f"algo={algo}", "+preset=defaults_v2"))
    net, optim = cfg.network, cfg.optim
    assert (net.actor_cells, net.critic_cells, net.critic_activation, net.critic_layer_norm) == (
        [400, 300], [400, 300], "silu", True)  # fmt: skip
    assert (optim.actor_lr, optim.critic_lr, optim.adversary_lr, optim.batch_size, optim.buffer_size) == (
        1e-4, 5e-4, 1e-4, 128, 500_000)  # fmt: skip
    assert cfg.env.reward_scale == 0.01 and cfg.train.init_random_frames == 10_000
    # and it differs from today's defaults in each of those (so the studies' scripts must name it)
    today = to_config(_compose(f"algo={algo}"))
    assert today.network.critic_cells == [256, 256] and today.env.reward_scale == 1.0
    assert today.optim.batch_size == 256 and today.train.init_random_frames == 25_000


@pytest.mark.parametrize(
    ("study", "pattern", "own_keys"),
    [
        ("hopper-v4", "**/train/*/seed-*/config.yaml", ()),  # train.sh: the preset, 64-64
        ("hopper-v4-v1", "train/*/config.yaml", ("critic_layer_norm",)),  # +sweep=hopper_study: plain critic
    ],
)
def test_the_recorded_studies_trained_at_the_defaults_v2_preset(study, pattern, own_keys):
    """Every recorded Hopper study run has +preset=defaults_v2's values (the author group: ear_author's)."""
    configs = sorted((Path(CONF).parent / "docs" / "results" / study / "record").glob(pattern))
    assert len(configs) >= 8
    preset = {"v2": OmegaConf.load(Path(CONF) / "preset" / "defaults_v2.yaml"),
              "author": OmegaConf.load(Path(CONF) / "preset" / "ear_author.yaml")}  # fmt: skip
    for path in configs:
        saved = OmegaConf.load(path)
        expected = preset["author" if "author" in path.parts else "v2"]
        for group in ("optim", "exploration", "env", "train"):
            for key, value in expected[group].items():
                assert saved[group][key] == value, (path, group, key)
        for key in {"actor_activation", "critic_activation", "critic_layer_norm"} - set(own_keys):
            assert saved.network[key] == expected.network[key], (path, key)
    # and the scripts that trained them still compose to those values
    script = compose_config(["+sweep=hopper_study", "algo=ddpg"]) if study == "hopper-v4-v1" else None
    if script is not None:
        assert (script.optim.batch_size, script.env.reward_scale, script.network.critic_layer_norm) == (
            128,
            0.01,
            False,
        )


def test_the_main_job_record_trained_at_todays_defaults():
    """docs/results/learning/record_main/: each run's config is run.py's defaults plus main_job.sh's own
    overrides (its budget and evaluation), so the record measures the main job at today's defaults."""
    record = Path(CONF).parent / "docs" / "results" / "learning" / "record_main"
    configs = sorted(record.glob("*/seed-*/config.yaml"))
    assert {p.parent.parent.name for p in configs} == {"ear_ddpg", "ar_ddpg_1"}
    algo = {"ear_ddpg": ["algo=ear_ddpg"], "ar_ddpg_1": ["algo=ar_ddpg", "algo.update_ratio=1"]}
    for path in configs:
        saved = OmegaConf.load(path)
        seed = int(path.parent.name.removeprefix("seed-"))
        expected = _compose(*algo[path.parent.parent.name], "env=Hopper-v4", "alpha=0.1", f"seed={seed}")
        for group in ("algo", "network", "optim", "exploration", "env"):
            assert OmegaConf.to_container(saved[group]) == OmegaConf.to_container(expected[group]), (
                path,
                group,
            )
        own = {
            "total_frames": 300_000,
            "eval_every": 20_000,
            "eval_episodes": 10,
            "checkpoint_every": 100_000,
        }
        train = {k: v for k, v in OmegaConf.to_container(saved.train).items() if k not in own}
        assert train == {k: v for k, v in OmegaConf.to_container(expected.train).items() if k not in own}
        assert {k: saved.train[k] for k in own} == own, path


def test_tessler_preset():
    cfg = _compose("algo=ar_ddpg", "+preset=tessler")
    assert cfg.network.actor_cells == [64, 64] and cfg.algo.schedule == "alternate"
    validate_config(to_config(cfg))


def test_fujimoto_preset_is_the_td3_papers_settings():
    cfg = to_config(_compose("algo=td3", "+preset=fujimoto"))
    assert (cfg.optim.actor_lr, cfg.optim.critic_lr, cfg.optim.batch_size) == (3e-4, 3e-4, 256)
    assert cfg.env.reward_scale == 1.0 and cfg.train.init_random_frames == 25_000
    assert not cfg.network.critic_layer_norm
    validate_config(cfg)


def test_curriculum_alpha():
    cfg = to_config(_compose("algo=ear_ddpg", "algo.alpha_curriculum=true", "alpha=0.1"))
    assert training_alpha(cfg, 0) == 0.0
    assert training_alpha(cfg, 12_000) == pytest.approx(0.002)
    assert training_alpha(cfg, 10_000_000) == 0.1
    assert training_alpha(to_config(_compose("algo=ddpg")), 5000) == 0.0


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("algo.alpah=0.1", "alpah"),
        ("seed=abc", "seed"),
        ("train.total_frames=lots", "total_frames"),
        ("env=Pong-v5", "Pong-v5"),
    ],
)
def test_compose_errors(override, match):
    with pytest.raises(ConfigCompositionException) as info:
        _compose(override)
    assert match in str(info.value) + str(info.value.__cause__)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        # Enum choices: OmegaConf names the bad value and the valid ones at compose time
        (["algo=ar_ddpg", "algo.schedule=sometimes"], ["sometimes", "alternate", "extra"]),
        (["algo=ear_ddpg", "algo.search=grid"], ["grid", "exhaustive", "sign", "auto"]),
        (["exploration.noise=pink"], ["pink", "gaussian", "ou"]),
        (["network.critic_activation=gelu"], ["gelu", "relu", "silu"]),
        (["logger=csv", "logger.backend=tensorboard"], ["tensorboard", "wandb"]),
        (["device=tpu"], ["tpu", "cpu", "cuda", "auto"]),
        # one schema per algorithm: another algorithm's knob is an unknown key, not a silent no-op
        (["algo=ddpg", "algo.update_ratio=10"], ["update_ratio"]),
        (["algo=ear_ddpg", "algo.schedule=alternate"], ["schedule"]),
        (["algo=ar_ddpg", "algo.search=sign"], ["search"]),
    ],
)
def test_choice_and_schema_errors_at_compose_time(overrides, match):
    with pytest.raises(ConfigCompositionException) as info:
        _compose(*overrides)
    text = str(info.value) + str(info.value.__cause__)
    for word in match:
        assert word in text, (word, text)


def test_each_algorithm_gets_its_own_schema_and_typed_choices():
    from torchrl_robust.config import ARDDPGConfig, DDPGConfig, EARDDPGConfig, Schedule

    ar = to_config(_compose("algo=ar_ddpg_10", "algo.schedule=alternate"))
    assert type(ar.algo) is ARDDPGConfig and ar.algo.update_ratio == 10
    assert ar.algo.schedule is Schedule.alternate and ar.algo.schedule == "alternate"
    assert f"{ar.algo.schedule}" == "alternate" and str(ar.algo.schedule) == "alternate"
    assert type(to_config(_compose("algo=ddpg")).algo) is DDPGConfig
    assert type(to_config(_compose("algo=ear_ddpg")).algo) is EARDDPGConfig


@pytest.mark.parametrize("override", ["+algo.alpah=0.3", "+alpah=0.3", "+env.reward_scael=1"])
def test_force_added_typos_are_rejected(override):
    """Hydra's + adds a key past the schema; the typed config must not drop it silently."""
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \[.*" + override[1:].split("=")[0]):
        to_config(_compose(override))


def test_saved_flat_configs_of_earlier_runs_still_load():
    """Runs recorded before the per-algorithm schemas carried every algorithm's fields."""
    from torchrl_robust.config import config_to_dict

    legacy = {
        "algo": {
            "name": "ddpg", "update_ratio": 1, "schedule": "extra", "search": "exhaustive",
            "max_vertices": 4096, "alpha_curriculum": False, "curriculum_step": 0.001,
            "curriculum_every": 5000,
        },
        "alpha": 0.1,
    }  # fmt: skip
    cfg = to_config(legacy)
    assert config_to_dict(cfg)["algo"] == {"name": "ddpg"}
    legacy["algo"].update(name="ar_ddpg", update_ratio=10)
    assert to_config(legacy).algo.update_ratio == 10
    with pytest.raises(Exception, match="alpah"):
        to_config({"algo": {"name": "ear_ddpg", "alpah": 0.3}})  # a typo is still an error
    with pytest.raises(ValueError, match=r"algo.name='ppo' is not one of"):
        to_config({"algo": {"name": "ppo"}})


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["alpha=1.5"], r"alpha=1.5 is outside \[0, 1\]"),
        (["compile=max"], r"compile='max' is not one of \['none', 'default', 'reduce-overhead'\]"),
        (["alpha=-0.1"], r"alpha=-0.1 is outside"),
        (["algo=ar_ddpg", "algo.update_ratio=0"], "algo.update_ratio=0 must be >= 1"),
        (["env.name=NoSuchEnv-v0"], "env.name='NoSuchEnv-v0' is not a registered gymnasium env"),
        (["train.total_frames=1001"], "not a multiple of train.frames_per_batch"),
        (["exploration.noise=ou"], "exploration.noise='ou' with exploration.target='mixed'"),
        (["optim.buffer_size=10"], "optim.buffer_size=10 is smaller than optim.batch_size"),
        (["train.total_frames=10000", "train.init_random_frames=10000"], "the run would never learn"),
        (["optim.actor_lr=0"], "optim.actor_lr=0.0 must be positive"),
        (["env.reward_scale=0"], "env.reward_scale=0.0 must be positive"),
        (
            ["algo.alpha_curriculum=true", "algo.curriculum_every=0"],
            "must be positive with algo.alpha_curriculum",
        ),
        (["algo.max_vertices=0"], "algo.max_vertices=0 must be >= 1"),
        (["grid.episodes=0"], "grid.episodes=0 must be >= 1"),
        (["grid.masses=[]"], "grid.masses=\\[\\] must be a non-empty list"),
        (["grid.perturbations=[worst:0.1]"], "kind 'worst'"),
        (["env.mass_scale=0"], "env.mass_scale=0.0 must be a positive factor"),
    ],
)
def test_validation_errors(overrides, match):
    cfg = to_config(_compose(*overrides))
    with pytest.raises(ValueError, match=match):
        validate_config(cfg)


def test_basename_resolver_names_an_evaluation_job_after_its_run():
    from omegaconf import OmegaConf

    from torchrl_robust.config import register_configs

    register_configs()
    cfg = OmegaConf.create(
        {
            "checkpoint": "outputs/study/hopper-v4/3_algo-ear_ddpg__seed-0",
            "sub": "${trr_basename:${checkpoint}}",
        }
    )
    assert cfg.sub == "3_algo-ear_ddpg__seed-0"


def _leaves(tree: dict, prefix: str = "") -> dict:
    """``{"optim.batch_size": 256, ...}``: a composed config's leaves by dotted key."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_the_learning_ladder_goes_from_the_earlier_defaults_to_todays_one_change_a_rung():
    """benchmarks/learning_ladder.py: rung 0 is +preset=defaults_v2, the last is run.py's defaults, each rung
    changes exactly the keys it names, and every recorded job composes to its rung's settings today."""
    sys.path.insert(0, str(Path(CONF).parent / "benchmarks"))
    try:
        from learning_ladder import RUNGS, rung_overrides
    finally:
        sys.path.pop(0)
    run_keys = {"train.total_frames", "train.eval_every", "train.eval_episodes", "train.eval_adversary",
                "logger.backend", "threads"}  # fmt: skip
    composed = [
        _leaves(OmegaConf.to_container(_compose(*rung_overrides(name, 0, 200_000)))) for name, *_ in RUNGS
    ]
    preset = _leaves(OmegaConf.to_container(_compose("algo=ddpg", "+preset=defaults_v2")))
    today = _leaves(OmegaConf.to_container(_compose("algo=ddpg")))
    assert {k: v for k, v in composed[0].items() if k not in run_keys} == {
        k: v for k, v in preset.items() if k not in run_keys
    }
    # the last rung is today's defaults but for the buffer, which no run of 500k frames or fewer fills, and
    # the adversary's learning rate, which DDPG (no adversary) never reads
    last = {k for k in today if k not in run_keys and composed[-1][k] != today[k]}
    assert last == {"optim.buffer_size", "optim.adversary_lr"}, last
    for (name, _, changes), before, after in zip(RUNGS[1:], composed[:-1], composed[1:], strict=True):
        named = {c.split("=")[0] for c in changes}
        changed = {k for k in after if after[k] != before[k]}
        assert changed == named, (name, changed, named)
    # the recorded jobs: trained before the preset existed (then run.py's defaults) or with it
    for path in sorted((Path(CONF).parent / "benchmarks" / "learning_ladder" / "runs").glob("*-seed*.json")):
        job = json.loads(path.read_text())
        assert path.name == f"{job['rung']}-seed{job['seed']}.json"
        recorded = list(job["overrides"])
        if "+preset=defaults_v2" not in recorded:
            recorded.append("+preset=defaults_v2")
        expected = rung_overrides(job["rung"], job["seed"], job["frames"])
        assert OmegaConf.to_container(_compose(*recorded)) == OmegaConf.to_container(_compose(*expected)), (
            path
        )


def test_the_ladders_report_says_which_wall_times_are_a_resumed_jobs_last_attempt():
    """A job resumed from a checkpoint times only its last attempt: the report says so, job by job."""
    sys.path.insert(0, str(Path(CONF).parent / "benchmarks"))
    try:
        from learning_ladder import markdown, summarise
    finally:
        sys.path.pop(0)
    curve = [{"frames": 10_000 * i, "return": 100.0 * i, "episode_length": 80.0, "q_bias_ratio": 2.0}
             for i in range(1, 6)]  # fmt: skip
    runs = [
        {"rung": "size_256", "seed": 0, "curve": curve, "wall_s": 3000.0, "resumed_from": None},
        {"rung": "size_256", "seed": 1, "curve": curve, "wall_s": 1800.0, "resumed_from": 54_200},
        {"rung": "defaults_v2", "seed": 0, "curve": curve, "wall_s": 600.0},  # recorded before the key
    ]
    text = markdown(summarise(runs), "cmd")
    assert "defaults_v2 10; size_256 50, 30 (from 54k)." in text
