"""Entry point: `python train.py [key=value ...]` (Hydra). Until the trainer lands it runs the
rollout demo: the scripted expert and a random policy on every task, printing what happened."""

import hydra
import jax
from omegaconf import DictConfig

from sage_jax import demo
from sage_jax.sim import tasks


@hydra.main(config_path="sage_jax/configs", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    jax.config.update("jax_compilation_cache_dir", cfg.cache_dir)
    unknown = [t for t in cfg.tasks if t not in tasks.names()]
    if unknown:
        raise SystemExit(f"unknown task(s) {unknown}; allowed: {tasks.names()}")
    demo.run(list(cfg.tasks), int(cfg.num_envs), int(cfg.seed))


if __name__ == "__main__":
    main()
