"""`python train.py task=drawer algo=grpo [key=value ...]` (Hydra; `-m` sweeps)."""

import hydra
from omegaconf import DictConfig, OmegaConf

from sage_jax.algos import distributed, loop


@hydra.main(config_path="sage_jax/configs", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    distributed.initialize_from_environment()  # multi-host: one process per host
    print(loop.cli(OmegaConf.to_container(cfg, resolve=True)))


if __name__ == "__main__":
    main()
