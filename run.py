"""Train DDPG, AR-DDPG or EAR-DDPG: ``python run.py algo=ear_ddpg env=Hopper-v4 alpha=0.1``.

With ``checkpoint=<run dir>`` it evaluates that run on ``grid`` instead, e.g.
``python run.py -m +sweep=body_mass checkpoint=<run dir>``.

A thin Hydra entry point; the trainer, the evaluation job, factories and config
schema live in ``torchrl_robust``.
"""

import logging
import sys
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_robust.app import UsageError, check_command_line, describe, exit_on_usage_error, validated
from torchrl_robust.config import register_configs

register_configs()
log = logging.getLogger("torchrl_robust")


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> dict:
    run_dir = HydraConfig.get().runtime.output_dir
    started = time.time()
    try:
        # before any work; a bad value removes the folder Hydra has just made
        config = validated(cfg, run_dir)
    except UsageError as err:
        exit_on_usage_error(err)
    if config.checkpoint:
        # an evaluation job imports torch only for the runs it evaluates (a rerun that finds them done: none)
        from torchrl_robust.evaluation.job import run_grid_job

        payload = run_grid_job(config, run_dir)
        runs, reused, seconds = len(payload["runs"]), payload["reused_runs"], payload["evaluated_s"]
        done = f"evaluated in {seconds:.1f} s"
        if payload.get("reused"):
            done = "already evaluated (resume)"
        elif reused:
            done = f"evaluated: {runs - reused} in {seconds:.1f} s, {reused} from earlier results"
        log.info("%d run(s) %s -> %s/grid.json", runs, done, run_dir)
        return payload
    # torch, TorchRL and the trainer only now: a bad command line or --help answers without them
    from torchrl_robust.trainers import train, train_seeds

    if config.seeds:
        # one seed-vectorised job: seed s fills <run dir>/seed-<s>/ as a single run would
        results = train_seeds(config, run_dir)
        for result in results:
            log.info("%s", describe(result, started))
        per_seed = results[0]["sec_per_1k_steps"]
        log.info("%d seeds, %.2f s / 1k steps per seed -> %s", len(results), per_seed, run_dir)
        if any(r["status"] != "complete" for r in results):
            sys.exit(130)
        return {"runs": results}
    result = train(config, run_dir)
    log.info("%s -> %s", describe(result, started), run_dir)
    if result["status"] != "complete":
        sys.exit(130)
    return result


if __name__ == "__main__":
    try:
        check_command_line(sys.argv[1:], Path(__file__).resolve().parent / "conf")
    except UsageError as err:
        exit_on_usage_error(err)
    main()
