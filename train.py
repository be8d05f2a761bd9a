"""`python train.py task=drawer algo=grpo [key=value ...]` (Hydra; `-m` sweeps)."""

import json
import pathlib

import hydra
from omegaconf import DictConfig, OmegaConf

from sage_jax.algos import distributed, loop
from sage_jax.cache import use_compilation_cache
from sage_jax.io.checkpoint import CheckpointError


@hydra.main(config_path="sage_jax/configs", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    distributed.initialize_from_environment()  # multi-host: one process per host
    use_compilation_cache(cfg.cache_dir)
    if cfg.resume:
        run_dir = pathlib.Path(cfg.resume)
        saved = run_dir / "config.json"
        if not saved.is_file():
            raise SystemExit(f"resume={cfg.resume}: no config.json there (not a run directory)")
        resolved = json.loads(saved.read_text())
    else:
        resolved = OmegaConf.to_container(cfg, resolve=True)
        resolved.pop("hydra", None)
    try:
        train_cfg = loop.train_config(resolved)
    except loop.ConfigError as e:
        raise SystemExit(f"config error: {e}") from None
    except CheckpointError as e:
        raise SystemExit(f"resume={cfg.resume}: {e}") from None
    run_dir = (pathlib.Path(cfg.resume) if cfg.resume else
               pathlib.Path(cfg.run_dir) if cfg.run_dir else loop.default_run_dir(train_cfg))
    try:
        rows = loop.run(train_cfg, run_dir, resolved, resume=bool(cfg.resume),
                        checkpoint_every=int(resolved["checkpoint_every"]),
                        keep_checkpoints=int(resolved["keep_checkpoints"]),
                        max_iterations=cfg.max_iterations, devices=cfg.devices,
                        rollout_log_every=int(resolved.get("rollout_log_every", 0)),
                        rollout_log_envs=int(resolved.get("rollout_log_envs", 2)),
                        warmup_from=None if cfg.resume else resolved.get("warmup_from"))
    except loop.ConfigError as e:
        raise SystemExit(f"config error: {e}") from None
    except CheckpointError as e:
        raise SystemExit(f"resume={cfg.resume}: {e}") from None
    last = rows[-1] if rows else {}
    print(f"run: {run_dir} | iterations {len(rows)} | success {last.get('success')} | "
          f"reward {last.get('reward/reward')}")


if __name__ == "__main__":
    main()
