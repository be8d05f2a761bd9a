"""The outer training loop (Python): config → Trainer, progress bar, JSONL and TensorBoard
metrics, checkpoints every N iterations, resume from a run directory, a learning-curve PNG."""

from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib
import time
import typing
from collections.abc import Mapping

import jax
import numpy as np
from tqdm import tqdm

from sage_jax.algos import grpo, ppo
from sage_jax.algos.trainer import SageConfig, TrainConfig, Trainer
from sage_jax.io import checkpoint, plots
from sage_jax.io.metrics import MetricsLog
from sage_jax.io.tensorboard import ScalarWriter
from sage_jax.policy.state_policy import StatePolicyConfig
from sage_jax.policy.vla import VLAConfig

_SECTIONS = {"sage": SageConfig, "ppo": ppo.PPOConfig, "grpo": grpo.GRPOConfig,
             "policy": StatePolicyConfig, "vla": VLAConfig}


class ConfigError(ValueError):
    """A config key or value the trainer does not accept."""


def _build(cls, values: Mapping, path: str):
    """A frozen config dataclass from a mapping; unknown keys and bad types are named."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(f"unknown config key(s) {[f'{path}.{k}' for k in unknown]}; "
                          f"allowed under '{path}': {sorted(fields)}")
    kwargs = {}
    for name, value in values.items():
        hint = hints[name]
        if hint is tuple[int, ...]:
            value = tuple(int(v) for v in value)
        elif hint in (int, float, bool, str):
            if hint is bool and not isinstance(value, bool):
                raise ConfigError(f"'{path}.{name}' must be true or false, got {value!r}")
            try:
                value = hint(value)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"'{path}.{name}' must be {hint.__name__}, got {value!r}") from e
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"bad value under '{path}': {e}") from e


def train_config(cfg: Mapping) -> TrainConfig:
    """TrainConfig from a plain (resolved) config mapping, with the algo section by name."""
    cfg = dict(cfg)
    algo = dict(cfg.pop("algo", {"name": "ppo"}))
    name = algo.pop("name", "ppo")
    top = {k: cfg[k] for k in ("task", "seed", "num_envs", "total_steps") if k in cfg}
    sections = {"env": dict(cfg.get("env") or {})}
    for key, cls in _SECTIONS.items():
        if key in cfg and key not in ("ppo", "grpo"):
            sections[key] = _build(cls, cfg[key] or {}, key)
    if name in ("ppo", "grpo"):
        sections[name] = _build(_SECTIONS[name], algo, "algo")
    try:
        return TrainConfig(algo=name, **top, **sections)
    except (TypeError, ValueError) as e:
        raise ConfigError(str(e)) from e


def default_run_dir(cfg: TrainConfig, root: str = "runs") -> pathlib.Path:
    """runs/<task>-<algo>-<time>, with a -<n> suffix when that exists (sweeps start runs
    within the same second)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = pathlib.Path(root) / f"{cfg.task}-{cfg.algo}-{stamp}"
    path, n = base, 1
    while path.exists():
        path, n = base.with_name(f"{base.name}-{n}"), n + 1
    return path


def run(cfg: TrainConfig, run_dir: pathlib.Path, resolved: dict, resume: bool = False,
        checkpoint_every: int = 10, keep_checkpoints: int = 3,
        max_iterations: int | None = None, progress: bool = True) -> list[dict]:
    """Train; returns the metric rows. `resume` continues from the run dir's last checkpoint
    (the metrics then equal an uninterrupted run's); `max_iterations` stops early (tests)."""
    trainer = Trainer(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    log = MetricsLog(run_dir / "metrics.jsonl")
    board = ScalarWriter(run_dir / "tensorboard")
    iteration_fn = jax.jit(trainer.iteration)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(cfg.seed))
    start = 0
    ckpt_dir = run_dir / "checkpoints"
    if resume:
        found = checkpoint.list_checkpoints(ckpt_dir)
        if not found:
            raise checkpoint.CheckpointError(f"nothing to resume: no checkpoint in {ckpt_dir}")
        start, runner = checkpoint.load(found[-1], runner)
        log.truncate(start)
    else:
        (run_dir / "config.json").write_text(json.dumps(resolved, indent=1))
    stop = trainer.num_iterations if max_iterations is None else min(trainer.num_iterations,
                                                                      max_iterations)
    bar = tqdm(range(start, stop), initial=start, total=trainer.num_iterations,
               disable=not progress, desc=f"{cfg.task}/{cfg.algo}")
    for it in bar:
        tick = time.perf_counter()
        runner, metrics = iteration_fn(runner)
        metrics = jax.device_get(metrics)
        seconds = time.perf_counter() - tick
        row = {"iteration": it, "env_steps": (it + 1) * trainer.steps_per_iteration,
               "steps_per_s": trainer.steps_per_iteration / seconds,
               **{k: float(np.asarray(v)) for k, v in metrics.items()}}
        log.write(row)
        board.write(it, {k: v for k, v in row.items() if k != "iteration"})
        bar.set_postfix(sps=f"{row['steps_per_s']:.0f}", success=f"{row['success']:.2f}",
                        reward=f"{row['reward/reward']:.3f}")
        if (it + 1) % checkpoint_every == 0 or it + 1 == trainer.num_iterations:
            checkpoint.save(ckpt_dir, it + 1, runner, keep_checkpoints)
    rows = log.read()
    if rows and stop == trainer.num_iterations:
        plots.learning_curve(rows, run_dir / "learning_curve.png", f"{cfg.task} / {cfg.algo}")
    return rows
