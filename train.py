"""`python train.py task=drawer algo=grpo [key=value ...]` (Hydra; `-m` sweeps)."""

import hydra
from omegaconf import DictConfig, OmegaConf

from sage_jax.algos import distributed, loop


@hydra.main(config_path="sage_jax/configs", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    distributed.initialize_from_environment()  # multi-host: one process per host
    # SIGTERM/SIGINT caught for the process's whole life: during training they stop it after
    # the iteration in flight; after it, the run finishes writing and exits 0
    preemption = loop.Preemption().install()
    print(loop.cli(OmegaConf.to_container(cfg, resolve=True), preemption))


if __name__ == "__main__":
    main()
