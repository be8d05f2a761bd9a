"""The outer training loop (Python): a TrainConfig → a Trainer (or, with a sweep, a Population
of members sharing one), its jitted steps on the mesh, then per iteration: one jitted step, its
rows into metrics.jsonl and TensorBoard (one row and one TensorBoard run per member), checkpoints
every N iterations and MCAP rollout logs; resume from a run directory, RL from another run's
warm-up, a learning-curve PNG (a sweep: its summary, sweep.json and figures) at the end.
`cli(mapping)` is train.py's whole body."""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import json
import os
import pathlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping

import jax
import numpy as np
from tqdm import tqdm

from sage_jax import tasks
from sage_jax.algos import (
    config,
    demos,
    determinism,
    distributed,
    population,
    rollout,
    trainers,
    warm_start,
)
from sage_jax.algos import record as rec
from sage_jax.algos.config import (
    RUN_KEYS,
    ConfigError,
    TrainConfig,
    from_mapping,
    to_mapping,
)
from sage_jax.algos.trainer import RunnerState, Trainer
from sage_jax.cache import use_compilation_cache
from sage_jax.io import checkpoint, lock, mcap, video
from sage_jax.io.metrics import MetricsLog, acted_alone
from sage_jax.io.tensorboard import ScalarWriter
from sage_jax.sim.env import ArticulationEnv


def default_run_dir(cfg: TrainConfig, root: str = "runs") -> pathlib.Path:
    """runs/<task>-<algo>-<time>, with a -<n> suffix when that exists (sweeps start runs
    within the same second)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = pathlib.Path(root) / f"{cfg.task}-{cfg.algo.name}-{stamp}"
    path, n = base, 1
    while path.exists():
        path, n = base.with_name(f"{base.name}-{n}"), n + 1
    return path


def run_dir_of(cfg: TrainConfig) -> pathlib.Path:
    """The run's directory: the one resumed, the one named, or a new default one."""
    return pathlib.Path(cfg.run.resume or cfg.run.run_dir or default_run_dir(cfg))


@dataclasses.dataclass(frozen=True)
class ShardedSteps:
    """The jitted functions of a Trainer or a Population with the runner laid out on the mesh
    (a trainer's env state split along `data` and the rest replicated; a population's member
    axis split): init(key), iteration(runner, *model.inputs) / sft_iteration(runner) ->
    (runner, metrics), start_rl(runner); the last two None for a trainer without a warm-up
    (the offline ones)."""

    shardings: object
    init: Callable
    iteration: Callable
    sft_iteration: Callable | None
    start_rl: Callable | None

    @staticmethod
    def build(model: Trainer | population.Population, mesh, key: jax.Array) -> ShardedSteps:
        """`key`: a trainer's PRNGKey, or a population's keys [M, 2]."""
        shape = jax.eval_shape(model.init, key)
        shardings = (model.shardings(shape) if isinstance(model, population.Population)
                     else distributed.runner_shardings(shape, mesh))
        jit = lambda f: jax.jit(f, out_shardings=(shardings, distributed.replicated(mesh)))
        warms = hasattr(model, "sft_iteration")
        return ShardedSteps(shardings=shardings,
                            init=jax.jit(model.init, out_shardings=shardings),
                            iteration=jit(model.iteration),
                            sft_iteration=jit(model.sft_iteration) if warms else None,
                            start_rl=(jax.jit(model.start_rl, out_shardings=shardings)
                                      if warms else None))


@dataclasses.dataclass
class Session:
    """One training run in progress: its config, trainer (a sweep's: the one its members
    share, and the population), jitted steps, the runner state, the iteration it is at, and
    (process 0 only) its metric writers (a TensorBoard run per member)."""

    cfg: TrainConfig
    run_dir: pathlib.Path
    trainer: Trainer
    steps: ShardedSteps
    runner: RunnerState
    iteration: int
    log: MetricsLog | None
    boards: list[ScalarWriter]
    population: population.Population | None = None
    record: Callable | None = None

    @property
    def main(self) -> bool:
        return self.log is not None


def start(cfg: TrainConfig, run_dir: pathlib.Path) -> Session:
    """The run's session at its first iteration to go: fresh, resumed from its last checkpoint
    (`run.resume`), from another run's warm-up (`run.warmup_from`: its rows copied and a
    checkpoint of it saved here), or fresh but for another run's policy (`run.policy_from`).
    A fresh run writes config.json first, so that one killed
    while it builds and compiles can be resumed; a config refused while building removes it."""
    try:
        determinism.use_deterministic_ops(cfg.run.deterministic)
    except ValueError as e:
        raise ConfigError(str(e)) from e
    main = distributed.is_main_process()
    written = main and not cfg.run.resume
    if written:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(to_mapping(cfg), indent=1))
    try:
        trainer, members, steps, key = built(cfg)
    except ConfigError:
        if written:
            (run_dir / "config.json").unlink()
        raise
    boards = [run_dir / "tensorboard"]
    if members:
        boards = [run_dir / "tensorboard" / members.label(m) for m in range(members.size)]
    session = Session(cfg=cfg, run_dir=run_dir, trainer=trainer, steps=steps,
                      runner=steps.init(key), iteration=0,
                      log=MetricsLog(run_dir / "metrics.jsonl") if main else None,
                      boards=[ScalarWriter(b) for b in boards] if main else [],
                      population=members)
    if cfg.run.resume:
        return _resumed(session)
    rows = []
    if cfg.run.warmup_from:
        runner, rows = warm_start.warmup_of(cfg.run.warmup_from, to_mapping(cfg),
                                            trainer.sft_iterations, session.runner)
        session.runner = jax.device_put(runner, steps.shardings)
        session.iteration = trainer.sft_iterations
    if cfg.run.policy_from:
        params = warm_start.policy_of(cfg.run.policy_from, session.runner.params)
        reference = params if session.runner.reference is not None else None
        session.runner = jax.device_put(
            session.runner.replace(params=params, reference=reference), steps.shardings)
    if main:
        for row in rows:
            _write(session, row)
    if cfg.run.warmup_from and cfg.run.checkpoint_every:  # the warm-up's end, to resume from
        save_checkpoint(session)
    return session


# This process's trainer and jitted steps, by the config they were built for.
_BUILT: dict[str, tuple] = {}
_KEEP_BUILT = 1  # the compiled programs of one config: memory stays that of one run


def built(cfg: TrainConfig) -> tuple[Trainer, population.Population | None, ShardedSteps,
                                     jax.Array]:
    """(trainer, population or None, jitted steps on the mesh, the init key) of a config,
    built once per process: a cut, resumed or repeated run of the same config (the run's own
    keys aside) reuses the traced and compiled programs."""
    mapping = {k: v for k, v in to_mapping(cfg).items() if k not in RUN_KEYS}
    what = json.dumps([mapping, cfg.run.devices, cfg.run.deterministic], sort_keys=True)
    if what not in _BUILT:
        try:
            mesh = distributed.make_mesh(cfg.run.devices)
            members = population.Population(cfg, mesh) if cfg.sweep.active else None
            trainer = members.trainer if members else trainers.make(cfg, mesh)
        except ValueError as e:  # devices, or a batch that does not split over them
            raise ConfigError(str(e)) from e
        key = members.keys if members else jax.random.PRNGKey(cfg.seed)
        while len(_BUILT) >= _KEEP_BUILT:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[what] = (trainer, members, ShardedSteps.build(members or trainer, mesh, key), key)
    return _BUILT[what]


def _resumed(session: Session) -> Session:
    """The session at the run directory's newest good checkpoint (a corrupt newer one skipped,
    with the reason printed), its metrics cut back to it; at iteration 0 when the run was cut
    before its first checkpoint."""
    directory = session.run_dir / "checkpoints"
    if not checkpoint.list_checkpoints(directory):
        print(f"{directory}: no checkpoint yet; starting from iteration 0", file=sys.stderr,
              flush=True)
        if session.main:
            session.log.truncate(0)
        return session
    path, skipped = checkpoint.newest_good(directory)
    for reason in skipped:
        print(f"skipped {reason}; resuming from {path.name}", file=sys.stderr, flush=True)
    step, runner = checkpoint.load(path, session.runner)
    session.runner = jax.device_put(runner, session.steps.shardings)
    session.iteration = step
    if session.main:
        session.log.truncate(step)
    return session


def iterate(session: Session) -> list[dict]:
    """One iteration (the warm-up's or RL's, handing over between them): the runner advanced
    and the iteration's metric rows (one per member; env steps and steps/s are a member's)."""
    trainer, it = session.trainer, session.iteration
    warm = it < trainer.sft_iterations
    if it == trainer.sft_iterations > 0:
        session.runner = session.steps.start_rl(session.runner)
    tick = time.perf_counter()
    if warm:
        session.runner, metrics = session.steps.sft_iteration(session.runner)
    else:
        inputs = (session.population or trainer).inputs
        session.runner, metrics = session.steps.iteration(session.runner, *inputs)
    metrics = distributed.gather_to_host(metrics)
    seconds = time.perf_counter() - tick
    session.iteration = it + 1
    base = {"iteration": it, "env_steps": trainer.env_steps(it + 1),
            "steps_per_s": (trainer.env_steps(it + 1) - trainer.env_steps(it)) / seconds}
    if session.population is None:
        return [{**base, **{k: float(np.asarray(v)) for k, v in metrics.items()}}]
    return [{**base, **session.population.member_fields(m),
             **{k: float(np.asarray(v)[m]) for k, v in metrics.items()}}
            for m in range(session.population.size)]


def _write(session: Session, row: dict) -> None:
    """One metric row into metrics.jsonl and its member's TensorBoard run (process 0)."""
    if session.main:
        session.log.write(row)
        scalars = {k: v for k, v in row.items()
                   if k not in ("iteration", "member", "seed") and not k.startswith("sweep.")}
        session.boards[row.get("member", 0)].write(int(row["iteration"]), scalars)


def save_checkpoint(session: Session) -> None:
    """A checkpoint of the runner at the session's iteration (every process joins the
    gather; process 0 writes)."""
    state = distributed.gather_to_host(session.runner)
    if session.main:
        checkpoint.save(session.run_dir / "checkpoints", session.iteration, state,
                        session.cfg.run.keep_checkpoints)


class Preemption:
    """SIGTERM and SIGINT while a run trains (as a scheduler sends before it kills): the first
    asks the run to stop after the iteration in flight, with a checkpoint (`signal` holds it);
    a second exits at once (status 128 + signal), leaving the last checkpoint written, which
    is whole (checkpoints are written atomically). Only in a single-process run's main thread:
    processes of a multi-host run would stop at different iterations."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self):
        self.signal: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> Preemption:
        if threading.current_thread() is threading.main_thread() and jax.process_count() == 1:
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def install(self) -> Preemption:
        """Catch the signals from now until the process ends: a command line's whole life, so a
        signal that comes after training, while the run finishes, lets it finish (exit 0)."""
        return self.__enter__()

    def _handle(self, signum: int, frame) -> None:
        if self.signal is not None:
            os._exit(128 + signum)
        self.signal = signum
        print(f"\n{signal.Signals(signum).name}: stopping after this iteration (send it again "
              "to stop at once)", file=sys.stderr, flush=True)


def _due(every: int, done: int, marks: tuple[int, ...]) -> bool:
    """Whether a periodic action is due after `done` iterations (every N and at the marks)."""
    return bool(every) and (done % every == 0 or done in marks)


def run(cfg: TrainConfig, run_dir: str | os.PathLike | None = None, progress: bool = True,
        plot: bool = True, preemption: Preemption | None = None) -> list[dict]:
    """Train (`cfg.run` says how the run is kept); returns the metric rows. A resumed run's
    rows equal an uninterrupted run's, on any number of devices. Checkpoints every
    `checkpoint_every` iterations, at the warm-up's end and at the end; every
    `rollout_log_every` iterations (and at the end) `rollout_log_envs` fresh envs are rolled
    out with the mean action into `rollouts/iteration_<n>.mcap` (the last one also as a GIF when
    MUJOCO_GL names an offscreen backend); `plot` draws the learning curve at the end. A
    SIGTERM or SIGINT stops it after the iteration in flight, with a checkpoint (`Preemption`:
    the caller's, when it holds the signals for longer than the training, as train.py does).
    Only process 0 writes files, holding the run directory's lock (a second run there is
    refused: `io.lock`)."""
    run_dir = pathlib.Path(run_dir or run_dir_of(cfg))
    with lock.hold(run_dir) if distributed.is_main_process() else contextlib.nullcontext():
        with contextlib.nullcontext(preemption) if preemption else Preemption() as held:
            return _train(cfg, run_dir, progress, plot, held)


def _train(cfg: TrainConfig, run_dir: pathlib.Path, progress: bool, plot: bool,
           preemption: Preemption) -> list[dict]:
    """`run`'s body, in a run directory this process may write; a signal that came before the
    first iteration (while compiling) stops it after that one."""
    session = start(cfg, run_dir)
    trainer, run_cfg = session.trainer, cfg.run
    total = trainer.total_iterations
    stop = total if run_cfg.max_iterations is None else min(total, run_cfg.max_iterations)
    bar = tqdm(range(session.iteration, stop), initial=session.iteration, total=total,
               disable=not (progress and session.main), desc=f"{cfg.task}/{cfg.algo.name}")
    stopped_early = False
    for _ in bar:
        rows = iterate(session)
        for row in rows:
            _write(session, row)
        row = rows[0]
        phase = f"sft β={row['sft_beta']:.2f}" if row["warmup"] else cfg.algo.name
        bar.set_postfix(phase=phase, sps=f"{len(rows) * row['steps_per_s']:.0f}",
                        success=f"{_mean(rows, 'success'):.2f}",
                        reward=f"{_mean(rows, 'reward/reward'):.3f}")
        done = session.iteration
        due = _due(run_cfg.checkpoint_every, done, (trainer.sft_iterations, total))
        if due or preemption.signal is not None:
            save_checkpoint(session)
        if preemption.signal is not None:
            bar.close()
            print(f"{signal.Signals(preemption.signal).name}: stopped after iteration "
                  f"{done} with a checkpoint; continue with: python train.py "
                  f"resume={run_dir}", flush=True)
            break
        if _all_reached(rows, run_cfg.stop_at_success):
            if not due:
                save_checkpoint(session)
            bar.close()
            print(f"every member's success is >= {run_cfg.stop_at_success} after iteration "
                  f"{done}: stopped (stop_at_success)", flush=True)
            stopped_early = True
            break
        if (session.main and session.population is None
                and _due(run_cfg.rollout_log_every, done, (total,))):
            session.record = session.record or recorder_of(trainer)
            log_rollouts(session.record, session.runner.params,
                         run_dir / "rollouts" / f"iteration_{done:06d}.mcap",
                         run_cfg.rollout_log_envs, cfg.seed,
                         trainer.env if done == total else None)
    if not session.main:
        return []
    rows = session.log.read()
    finished = session.iteration == total or stopped_early
    if session.population is not None and rows:
        finish_sweep(session.population, rows, run_dir, plot and finished)
    elif plot and rows and finished:
        from sage_jax.io import plots  # matplotlib only where a figure is drawn

        plots.learning_curve(rows, run_dir / "learning_curve.png",
                             f"{cfg.task} / {cfg.algo.name}")
    return rows  # a signal while finishing: the run is whole, it ends as it would


def _all_reached(rows: list[dict], threshold: float | None) -> bool:
    """Whether every member's own success (rows: one iteration's, one per member) is at least
    `threshold`; a rule of this iteration alone, so every process decides alike."""
    return threshold is not None and all(acted_alone(r) and r["success"] >= threshold
                                         for r in rows)


def _mean(rows: list[dict], key: str) -> float:
    """The mean of `key` over rows (the members of one iteration) where it is a number."""
    values = [r[key] for r in rows if r[key] is not None and np.isfinite(r[key])]
    return float(np.mean(values)) if values else float("nan")


def finish_sweep(members: population.Population, rows: list[dict], run_dir: pathlib.Path,
                 plot: bool) -> None:
    """A sweep's summary: sweep.json, the table printed, and (with `plot`) its figures."""
    summary = population.summary(rows, members.cfg)
    (run_dir / "sweep.json").write_text(json.dumps(summary, indent=1))
    print(population.table(summary))
    if plot:
        from sage_jax.io import plots

        plots.sweep_figures(run_dir)


def sweep_summary(rows: list[dict], run_dir, size: int) -> str:
    """A sweep's one-line summary: its iterations and the member whose latest measured success
    (an iteration where no episode ended has none) is the highest."""
    latest = {int(r["member"]): r for r in rows if r.get("success") is not None}
    best = max(latest.values(), key=lambda r: r["success"], default=None)
    iterations = int(rows[-1]["iteration"]) + 1 if rows else 0
    member = "—" if best is None else int(best["member"])
    success = "—" if best is None else f"{best['success']:.3f}"
    return (f"run: {run_dir} | sweep of {size} members | iterations {iterations} | "
            f"best member {member} success {success}")


def cli(mapping: Mapping, preemption: Preemption | None = None) -> str:
    """train.py: the run of a resolved Hydra config (with `resume=`, the saved config of that
    run, under this call's run keys max_iterations, devices and cache_dir); its one-line
    summary. A bad key or value, an unusable checkpoint or a failed write (a full disk) exits
    with its message. `preemption`: signals held by the caller (`run`'s)."""
    mapping = dict(mapping)
    resume = mapping.get("resume")
    if resume:
        saved = pathlib.Path(resume) / "config.json"
        if not saved.is_file():
            raise SystemExit(f"resume={resume}: no config.json there (not a run directory)")
        mapping = {**json.loads(saved.read_text()), "resume": resume,
                   **{k: mapping[k] for k in ("max_iterations", "devices", "cache_dir")
                      if k in mapping}}
    try:
        cfg = from_mapping(mapping)
        use_compilation_cache(cfg.run.cache_dir)
        run_dir = run_dir_of(cfg)
        print(f"devices: {jax.device_count()} × {jax.devices()[0].device_kind}")
        rows = run(cfg, run_dir, preemption=preemption)
    except ConfigError as e:
        raise SystemExit(f"config error: {e}") from None
    except lock.RunLockError as e:
        raise SystemExit(str(e)) from None
    except checkpoint.CheckpointError as e:
        raise SystemExit(f"resume={resume}: {e}" if resume else f"checkpoint error: {e}"
                         ) from None
    except OSError as e:  # a full disk (ENOSPC) or I/O error while writing the run
        raise SystemExit(f"cannot write {e.filename or run_dir}: {e.strerror or e}. Training "
                         f"stopped; what was written before is intact. Free space, then go on "
                         f"from the newest checkpoint: python train.py resume={run_dir}") from None
    if cfg.sweep.active:
        return sweep_summary(rows, run_dir, cfg.sweep.size)
    last = rows[-1] if rows else {}
    return (f"run: {run_dir} | iterations {len(rows)} | success {last.get('success')} | "
            f"reward {last.get('reward/reward')}")


def recorder_of(trainer: Trainer):
    """The rollout recorder of a trainer's policy (mean action)."""
    return rec.recorder(trainer.env, rollout.mean_action(trainer.apply), guide=trainer.guide)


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
                 checkpoint_path: str | os.PathLike | None = None,
                 member: int | None = None) -> tuple[Trainer, dict, int]:
    """(trainer, policy params, iteration) of a run: its config.json and its last checkpoint,
    or `checkpoint_path` (whose run dir, when not given, is the one it lies in); of a sweep,
    those of its member `member` (the trainer of that member's ordinary run)."""
    if run_dir is None and checkpoint_path is None:
        raise ConfigError("give a run directory or a checkpoint")
    if run_dir is None:
        run_dir = pathlib.Path(checkpoint_path).resolve().parent.parent
    run_dir = pathlib.Path(run_dir)
    config_file = run_dir / "config.json"
    if not config_file.is_file():
        raise ConfigError(f"{run_dir}: not a run directory (no config.json)")
    cfg = from_mapping(json.loads(config_file.read_text()))
    if cfg.sweep.active and not (member is not None and 0 <= member < cfg.sweep.size):
        raise ConfigError(f"{run_dir} is a sweep of {cfg.sweep.size} members: name one, "
                          f"member=0..{cfg.sweep.size - 1} (sweep.json lists them)")
    if checkpoint_path is None:
        checkpoint_path, _ = checkpoint.newest_good(run_dir / "checkpoints")
    if not pathlib.Path(checkpoint_path).is_file():
        raise checkpoint.CheckpointError(f"checkpoint {checkpoint_path} does not exist")
    if not cfg.sweep.active:
        trainer = trainers.make(cfg)
        template = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
        step, runner = checkpoint.load(checkpoint_path, template)
        return trainer, runner.params, step
    members = population.Population(cfg)
    step, runner = checkpoint.load(checkpoint_path, jax.eval_shape(members.init, members.keys))
    params = jax.tree.map(lambda x: x[member], runner.params)
    return trainers.make(config.member_config(cfg, member)), params, step


REFERENCE_POLICIES = ("expert", "random")


def acting_policy(task: str = "drawer", reference: str = "expert",
                  run_dir: str | os.PathLike | None = None,
                  checkpoint_path: str | os.PathLike | None = None, member: int | None = None
                  ) -> tuple[ArticulationEnv, rollout.Policy, dict | None, str,
                             rollout.GuideFn | None]:
    """(env, policy, params, its name, guide or None): with `run_dir` or `checkpoint_path`, a
    trained run's mean action on its own env, guided by its concept expert if it has one
    (`load_trained`); else a reference policy on `task`'s env, the scripted expert or uniform
    random actions. Raises ConfigError or CheckpointError."""
    if run_dir or checkpoint_path:
        trainer, params, step = load_trained(run_dir or None, checkpoint_path or None, member)
        return (trainer.env, rollout.mean_action(trainer.apply), params,
                f"{trainer.cfg.algo.name} iteration {step}", trainer.guide)
    env = tasks.make(task)
    policy = (demos.expert_policy(demos.scripted_expert(env)) if reference == "expert"
              else demos.random_policy(env))
    return env, policy, None, reference, None
