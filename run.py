"""Train DDPG, AR-DDPG or EAR-DDPG: ``python run.py algo=ear_ddpg env=Hopper-v4 alpha=0.1``.

With ``checkpoint=<run dir>`` it evaluates that run on ``grid`` instead, e.g.
``python run.py -m +sweep=body_mass checkpoint=<run dir>``.

A thin Hydra entry point; the trainer, the evaluation job, factories and config
schema live in ``torchrl_robust``.
"""

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_robust.config import register_configs, to_config
from torchrl_robust.evaluation.job import run_grid_job
from torchrl_robust.trainers import train, train_seeds

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> dict:
    run_dir = HydraConfig.get().runtime.output_dir
    if cfg.checkpoint:
        payload = run_grid_job(to_config(cfg), run_dir)
        runs, reused, seconds = len(payload["runs"]), payload["reused_runs"], payload["evaluated_s"]
        done = f"evaluated in {seconds:.1f} s"
        if payload.get("reused"):
            done = "already evaluated (resume)"
        elif reused:
            done = f"evaluated: {runs - reused} in {seconds:.1f} s, {reused} from earlier results"
        print(f"[torchrl_robust] {runs} run(s) {done} -> {run_dir}/grid.json")
        return payload
    if cfg.seeds:
        # one seed-vectorised job: seed s fills <run dir>/seed-<s>/ as a single run would
        results = train_seeds(to_config(cfg), run_dir)
        for result in results:
            print(
                f"[torchrl_robust] {result['status']}: {result['algo']} seed {result['seed']}, "
                f"{result['frames']} frames, eval return {result['final_eval_return']}"
            )
        per_seed = results[0]["sec_per_1k_steps"]
        print(f"[torchrl_robust] {len(results)} seeds, {per_seed:.2f} s/1k steps per seed -> {run_dir}")
        if any(r["status"] != "complete" for r in results):
            sys.exit(130)
        return {"runs": results}
    result = train(cfg, run_dir)
    print(
        f"[torchrl_robust] {result['status']}: {result['algo']} on {result['env']}, "
        f"{result['frames']} frames, eval return {result['final_eval_return']}, "
        f"{result['sec_per_1k_steps']:.2f} s/1k steps -> {run_dir}"
    )
    if result["status"] != "complete":
        sys.exit(130)
    return result


if __name__ == "__main__":
    main()
