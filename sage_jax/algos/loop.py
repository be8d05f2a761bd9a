"""The outer training loop (Python): config → Trainer, progress bar, JSONL and TensorBoard
metrics, checkpoints every N iterations, resume from a run directory, a learning-curve PNG."""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import pathlib
import sys
import time
import typing
from collections.abc import Callable, Mapping

import jax
import numpy as np
from tqdm import tqdm

from sage_jax.algos import determinism, distributed, grpo, ppo, sft
from sage_jax.algos import record as rec
from sage_jax.algos.trainer import SageConfig, TrainConfig, Trainer
from sage_jax.expert.tracker import TrackerConfig
from sage_jax.io import checkpoint, mcap, video
from sage_jax.io.metrics import MetricsLog
from sage_jax.io.tensorboard import ScalarWriter
from sage_jax.policy.state_policy import StatePolicyConfig
from sage_jax.policy.vla import VLAConfig

_SECTIONS = {"sage": SageConfig, "ppo": ppo.PPOConfig, "grpo": grpo.GRPOConfig,
             "sft": sft.SFTConfig, "policy": StatePolicyConfig, "vla": VLAConfig,
             "tracker": TrackerConfig}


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
    top = {k: cfg[k] for k in ("task", "warmup", "seed", "num_envs", "total_steps") if k in cfg}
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


# What a run may set apart from the run whose warm-up it starts from (`warmup_from`): the keys
# that act in RL alone, and the ablation's guidance and alignment arms (the warm-up, and its
# L_kcs guide, are the source's). Of the algo section the warm-up reads its name, and PPO's
# discount and value weight (the critic is fitted in the warm-up).
_RL_KEYS = ("total_steps", "sage.params", "sage.align", "sage.lambda_align",
            "sage.align_horizon")
_RUN_KEYS = ("run_dir", "resume", "warmup_from", "checkpoint_every", "keep_checkpoints",
             "rollout_log_every", "rollout_log_envs", "max_iterations", "devices", "cache_dir",
             "deterministic")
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
    default = _flat(dataclasses.asdict(TrainConfig()))

    def free(key: str) -> bool:
        return (key in _RL_KEYS or key.split(".")[0] in _RUN_KEYS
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


@dataclasses.dataclass(frozen=True)
class ShardedSteps:
    """The trainer's jitted functions with the runner laid out on the mesh (env state split
    along `data`, the rest replicated): init(key), iteration / sft_iteration(runner) ->
    (runner, metrics), start_rl(runner)."""

    shardings: object
    init: Callable
    iteration: Callable
    sft_iteration: Callable
    start_rl: Callable

    @staticmethod
    def build(trainer: Trainer, mesh, key: jax.Array) -> ShardedSteps:
        shardings = distributed.runner_shardings(jax.eval_shape(trainer.init, key), mesh)
        jit = lambda f: jax.jit(f, out_shardings=(shardings, distributed.replicated(mesh)))
        return ShardedSteps(shardings=shardings,
                            init=jax.jit(trainer.init, out_shardings=shardings),
                            iteration=jit(trainer.iteration),
                            sft_iteration=jit(trainer.sft_iteration),
                            start_rl=jax.jit(trainer.start_rl, out_shardings=shardings))


def run(cfg: TrainConfig, run_dir: pathlib.Path, resolved: dict, resume: bool = False,
        checkpoint_every: int | None = 10, keep_checkpoints: int = 3,
        max_iterations: int | None = None, progress: bool = True,
        plot: bool = True, devices: str | int = "auto", rollout_log_every: int = 0,
        rollout_log_envs: int = 2, warmup_from: str | os.PathLike | None = None) -> list[dict]:
    """Train; returns the metric rows. `resume` continues from the run dir's last checkpoint
    (the metrics then equal an uninterrupted run's, on any number of devices); `warmup_from`
    starts RL from another run's warm-up (`warmup_of`: its rows are copied, the warm-up is not
    run again, and a checkpoint of it is saved here to resume from); checkpoints
    every `checkpoint_every` iterations, at the warm-up's end and at the end (None: never);
    `max_iterations` stops early; `plot` draws the learning-curve PNG at the end (matplotlib);
    `devices` ("auto": all, or N) are the data-parallel mesh; every `rollout_log_every`
    iterations (and at the end; 0: never) `rollout_log_envs` fresh envs are rolled out with the
    mean action into `rollouts/iteration_<n>.mcap` (the last one also as a GIF when MUJOCO_GL
    names an offscreen backend). Only process 0 writes files."""
    try:
        determinism.use_deterministic_ops(bool(resolved.get("deterministic", False)))
        mesh = distributed.make_mesh(devices)
        trainer = Trainer(cfg, mesh)
    except ValueError as e:  # devices, or a batch that does not split over them
        raise ConfigError(str(e)) from e
    main = distributed.is_main_process()
    log = MetricsLog(run_dir / "metrics.jsonl") if main else None
    board = ScalarWriter(run_dir / "tensorboard") if main else None
    key = jax.random.PRNGKey(cfg.seed)
    steps = ShardedSteps.build(trainer, mesh, key)
    shardings, iteration_fn, sft_fn = steps.shardings, steps.iteration, steps.sft_iteration
    start_rl = steps.start_rl
    runner = steps.init(key)
    start = 0
    ckpt_dir = run_dir / "checkpoints"
    if resume:
        start, runner = checkpoint.load(checkpoint.latest(ckpt_dir), runner)
        runner = jax.device_put(runner, shardings)
        if main:
            log.truncate(start)
    else:
        warm_rows = []
        if warmup_from:
            runner, warm_rows = warmup_of(warmup_from, resolved, trainer.sft_iterations, runner)
            runner = jax.device_put(runner, shardings)
            start = trainer.sft_iterations
        if main:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "config.json").write_text(json.dumps(resolved, indent=1))
            for row in warm_rows:
                _write(log, board, row)
        if warmup_from and checkpoint_every:  # the warm-up's end, to resume from
            state = distributed.gather_to_host(runner)
            if main:
                checkpoint.save(ckpt_dir, start, state, keep_checkpoints)
    total = trainer.total_iterations
    stop = total if max_iterations is None else min(total, max_iterations)
    bar = tqdm(range(start, stop), initial=start, total=total, disable=not (progress and main),
               desc=f"{cfg.task}/{cfg.algo}")
    rows, record = [], None
    for it in bar:
        warm = it < trainer.sft_iterations
        if it == trainer.sft_iterations > 0:
            runner = start_rl(runner)
        tick = time.perf_counter()
        runner, metrics = (sft_fn if warm else iteration_fn)(runner)
        metrics = distributed.gather_to_host(metrics)
        seconds = time.perf_counter() - tick
        row = {"iteration": it, "env_steps": trainer.env_steps(it + 1),
               "steps_per_s": (trainer.env_steps(it + 1) - trainer.env_steps(it)) / seconds,
               **{k: float(np.asarray(v)) for k, v in metrics.items()}}
        rows.append(row)
        if main:
            _write(log, board, row)
        phase = f"sft β={row['sft_beta']:.2f}" if warm else cfg.algo
        bar.set_postfix(phase=phase, sps=f"{row['steps_per_s']:.0f}",
                        success=f"{row['success']:.2f}", reward=f"{row['reward/reward']:.3f}")
        if checkpoint_every and ((it + 1) % checkpoint_every == 0
                                 or it + 1 in (trainer.sft_iterations, total)):
            state = distributed.gather_to_host(runner)  # every process joins the gather
            if main:
                checkpoint.save(ckpt_dir, it + 1, state, keep_checkpoints)
        if main and rollout_log_every and ((it + 1) % rollout_log_every == 0 or it + 1 == total):
            record = record or recorder_of(trainer)
            log_rollouts(record, runner.params, run_dir / "rollouts" / f"iteration_{it + 1:06d}"
                         ".mcap", rollout_log_envs, cfg.seed,
                         trainer.env if it + 1 == total else None)
    if not main:
        return rows
    rows = log.read()
    if plot and rows and stop == total:
        from sage_jax.io import plots  # matplotlib only where a figure is drawn

        plots.learning_curve(rows, run_dir / "learning_curve.png", f"{cfg.task} / {cfg.algo}")
    return rows


def _write(log: MetricsLog, board: ScalarWriter, row: dict) -> None:
    """One iteration's metric row into metrics.jsonl and TensorBoard."""
    log.write(row)
    board.write(int(row["iteration"]), {k: v for k, v in row.items() if k != "iteration"})


def recorder_of(trainer: Trainer):
    """The rollout recorder of a trainer's policy (mean action)."""
    return rec.recorder(trainer.env, rec.mean_action(trainer.apply), guide=trainer.guide)


def log_rollouts(record, params, path: pathlib.Path, num_envs: int, seed: int,
                 env=None) -> None:
    """Record `num_envs` rollouts (fixed keys) and write them to `path`, and, given the env
    and an offscreen OpenGL backend (MUJOCO_GL), a GIF of them beside it; a failure is
    reported on stderr and never stops training."""
    try:
        keys = jax.random.split(jax.random.PRNGKey(seed + 10_007), num_envs)
        recording = record(keys, params)
        mcap.write(path, recording)
        if env is not None and os.environ.get("MUJOCO_GL") in video.BACKENDS:
            rec.write_video(env, keys, recording, path.with_suffix(".gif"))
    except Exception as e:  # a log must never take the run down
        print(f"warning: rollout log {path} not written: {type(e).__name__}: {e}",
              file=sys.stderr)


def load_trained(run_dir: str | os.PathLike | None = None,
                 checkpoint_path: str | os.PathLike | None = None) -> tuple[Trainer, dict, int]:
    """(trainer, policy params, iteration) of a run: its config.json and its last checkpoint,
    or `checkpoint_path` (whose run dir, when not given, is the one it lies in)."""
    if run_dir is None and checkpoint_path is None:
        raise ConfigError("give a run directory or a checkpoint")
    if run_dir is None:
        run_dir = pathlib.Path(checkpoint_path).resolve().parent.parent
    run_dir = pathlib.Path(run_dir)
    config_file = run_dir / "config.json"
    if not config_file.is_file():
        raise ConfigError(f"{run_dir}: not a run directory (no config.json)")
    trainer = Trainer(train_config(json.loads(config_file.read_text())))
    if checkpoint_path is None:
        checkpoint_path = checkpoint.latest(run_dir / "checkpoints")
    if not pathlib.Path(checkpoint_path).is_file():
        raise checkpoint.CheckpointError(f"checkpoint {checkpoint_path} does not exist")
    template = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    step, runner = checkpoint.load(checkpoint_path, template)
    return trainer, runner.params, step
