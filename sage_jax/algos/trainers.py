"""The trainer of a config: `Trainer` for the online algorithms (PPO, GRPO), `OfflineTrainer`
for those that learn from a recorded dataset (SFT, CQL)."""

from __future__ import annotations

from sage_jax.algos.config import TrainConfig
from sage_jax.algos.offline import OfflineTrainer
from sage_jax.algos.trainer import Trainer


def make(cfg: TrainConfig, mesh=None) -> Trainer | OfflineTrainer:
    """The trainer `cfg.algo` needs."""
    return OfflineTrainer(cfg, mesh) if cfg.offline else Trainer(cfg, mesh)
