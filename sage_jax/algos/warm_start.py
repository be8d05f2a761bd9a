"""Training from another run: from its warm-up (`warmup_from=`: that run's checkpoint at the
warm-up's end and its warm-up rows, refused where the warm-up read another config than this
run's), or from its policy (`policy_from=`: the parameters of its newest checkpoint, on this
run's task, with this run's optimiser, envs and iteration count)."""

from __future__ import annotations

import json
import os
import pathlib
from collections.abc import Mapping

import jax

from sage_jax.algos import config, distributed, population, trainers
from sage_jax.algos.config import RUN_KEYS, ConfigError, TrainConfig, to_mapping
from sage_jax.io import checkpoint
from sage_jax.io.metrics import MetricsLog

# What a run may set apart from the run whose warm-up it starts from (`warmup_from`): the keys
# that act in RL alone, and the ablation's guidance and alignment arms (the warm-up, and its
# L_kcs guide, are the source's). Of the algo section the warm-up reads its name, and PPO's
# discount and value weight (the critic is fitted in the warm-up).
_RL_KEYS = ("total_steps", "sage.params", "sage.align", "sage.lambda_align",
            "sage.align_horizon")
_WARMUP_ALGO_KEYS = ("algo.name", "algo.gamma", "algo.value_coef")


def _flat(cfg: Mapping, prefix: str = "") -> dict:
    """{'a.b': value} of a nested config mapping."""
    out = {}
    for key, value in cfg.items():
        if isinstance(value, Mapping):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def warmup_mismatch(source: Mapping, resolved: Mapping) -> list[str]:
    """The keys that the warm-up reads and in which `resolved` differs from the config of the
    run whose warm-up it would start from; [] when it may. A key one of them lacks (a run
    from before the key existed) counts as its default."""
    a, b = _flat(source), _flat(resolved)
    default = _flat(to_mapping(TrainConfig()))

    def free(key: str) -> bool:
        return (key in _RL_KEYS or key.split(".")[0] in RUN_KEYS
                or (key.startswith("algo.") and key not in _WARMUP_ALGO_KEYS))
    return sorted(k for k in set(a) | set(b)
                  if not free(k) and a.get(k, default.get(k)) != b.get(k, default.get(k)))


def warmup_of(source: str | os.PathLike, resolved: Mapping, sft_iterations: int, template
              ) -> tuple[object, list[dict]]:
    """The runner at the end of another run's warm-up (its checkpoint of iteration
    `sft_iterations`, shaped like `template`) and its warm-up's metric rows."""
    source = pathlib.Path(source)
    name = f"warmup_from={source}"
    if sft_iterations == 0:
        raise ConfigError(f"{name}: this run has no warm-up to share (warmup=sft and "
                          "sft.iterations > 0 are needed)")
    saved = source / "config.json"
    if not saved.is_file():
        raise ConfigError(f"{name}: no config.json there (not a run directory)")
    differ = warmup_mismatch(json.loads(saved.read_text()), resolved)
    if differ:
        raise ConfigError(f"{name}: its warm-up ran with other values of {differ}; only "
                          f"{list(_RL_KEYS)} and the algo section's RL keys may differ")
    try:
        _, runner = checkpoint.load(checkpoint.at(source / "checkpoints", sft_iterations),
                                    template)
    except checkpoint.CheckpointError as e:
        raise ConfigError(f"{name}: {e}") from None
    rows = [r for r in MetricsLog(source / "metrics.jsonl").read()
            if r["iteration"] < sft_iterations]
    if len(rows) != sft_iterations:
        raise ConfigError(f"{name}: its metrics.jsonl holds {len(rows)} of the "
                          f"{sft_iterations} warm-up rows")
    return runner, rows


def policy_of(source: str | os.PathLike, params: dict) -> dict:
    """The policy parameters (the observation normaliser's statistics with them) of another
    run's newest checkpoint, checked against this run's `params` (a sweep's stacked per member:
    the source must have as many members, member m starting from its member m)."""
    source = pathlib.Path(source)
    name = f"policy_from={source}"
    saved = source / "config.json"
    if not saved.is_file():
        raise ConfigError(f"{name}: no config.json there (not a run directory)")
    source_cfg = config.from_mapping(json.loads(saved.read_text()))
    try:
        path = checkpoint.latest(source / "checkpoints")
        _, runner = checkpoint.load(path, _runner_shape(source_cfg))
    except (checkpoint.CheckpointError, FileNotFoundError) as e:
        raise ConfigError(f"{name}: {e}") from None
    theirs = jax.tree_util.tree_flatten_with_path(runner.params)[0]
    ours = jax.tree_util.tree_flatten_with_path(params)[0]
    if [k for k, _ in theirs] != [k for k, _ in ours]:
        raise ConfigError(f"{name}: its policy has other parameters than this run's "
                          f"(policy.kind {source_cfg.policy.kind!r} there)")
    for (key, a), (_, b) in zip(theirs, ours, strict=True):
        if a.shape != b.shape:
            raise ConfigError(f"{name}: its policy's {jax.tree_util.keystr(key)} is "
                              f"{list(a.shape)}, this run's {list(b.shape)} (another network "
                              "width, observation, or number of sweep members)")
    return runner.params


def _runner_shape(cfg: TrainConfig):
    """The shapes of a config's runner state (nothing computed or compiled)."""
    mesh = distributed.make_mesh(1)
    if cfg.sweep.active:
        members = population.Population(cfg, mesh)
        return jax.eval_shape(members.init, members.keys)
    return jax.eval_shape(trainers.make(cfg, mesh).init, jax.random.PRNGKey(cfg.seed))
