"""How far CQL's backup falls below the data: at each recorded state s' that is not an
episode's last, the target critic's Q(s', a'_data) − Q(s', a') for the actor's sample a' ~ π(s')
and its mode, and |a' − a'_data| per action dimension, from a run's newest checkpoint.

    python -m experiments.cql_backup_gap RUN_DIR...

A gap δ in every backup lowers the critic's fixed point by γ·δ / (1 − γ): with γ = 0.99, a
gap of 1 costs ~100 against returns bounded to [0, 100]."""

from __future__ import annotations

import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.algos import config, offline
from sage_jax.io import checkpoint
from sage_jax.policy import state_policy


def backup_gap(run_dir: pathlib.Path) -> dict:
    """The gap's mean at the actor's sample and mode, Q(s', a'_data)'s mean and the per-dimension
    action distance, at the newest checkpoint of the CQL run in `run_dir`."""
    cfg = config.from_mapping(json.loads((run_dir / "config.json").read_text()))
    trainer = offline.OfflineTrainer(cfg)
    _, runner = checkpoint.load(checkpoint.latest(run_dir / "checkpoints"),
                                trainer.init(jax.random.PRNGKey(0)))
    params, (data,) = runner.params, trainer.inputs
    x_next = state_policy.normalized_state(params, data.next_obs)
    a_data = jnp.roll(data.action, -1, axis=0)  # the next step's recorded action
    dist = offline.actor(params["actor"], x_next)
    a_sample, _ = dist.sample_and_log_prob(jax.random.PRNGKey(1))
    q = lambda a: np.asarray(jnp.min(offline.q_values(params["target"], x_next, a), 0))  # noqa: E731
    within = ~np.asarray(data.final)
    q_data = q(a_data)[within]
    return {"run": run_dir.name, "q_data": float(q_data.mean()),
            "gap_sample": float((q_data - q(a_sample)[within]).mean()),
            "gap_mode": float((q_data - q(dist.mode())[within]).mean()),
            "action_distance": np.abs(np.asarray(a_sample - a_data))[within].mean(0).round(3)
            .tolist()}


def main(argv: list[str] | None = None) -> None:
    for run_dir in (argv if argv is not None else sys.argv[1:]):
        print(json.dumps(backup_gap(pathlib.Path(run_dir))))


if __name__ == "__main__":
    main()
