"""Training throughput against env-only throughput at the same B, in one run: control-steps/s
of a full jitted RL iteration (rollout + advantages + minibatch epochs) of train.py's config,
beside the env alone stepping random actions for as many steps (benchmarks/env_throughput.py).
`--devices N` runs the iteration as train.py does, on a data-parallel mesh of N devices (the
batch is the total over them); without it, plain jit on the default device. `--warmup` times
the SFT warm-up's iteration instead (expert-labelled episodes + `sft.epochs` of updates).
`--members M` times a sweep's population of M members sharing the batch (num_envs / M envs
each, one program `vmap`ped over them) instead of one run; rows carry the first iteration's
seconds (compile included) too. `--stages` times the RL iteration's stages, each jitted alone
on the inputs of one real iteration: the rollout with and without the concept expert, the
update's samples (advantages; L_align's frozen teacher features), the gradient steps, and the
whole iteration, beside the env alone stepping as many steps (the camera included).

    python -m benchmarks.train_throughput --batch 4096 16384 32768 --set algo=grpo
    python -m benchmarks.train_throughput --batch 16384 --members 1 16 --set algo=ppo task=door
    python -m benchmarks.train_throughput --batch 16384 --devices 1
    python -m benchmarks.train_throughput --batch 1024 --warmup --set sft.epochs=32
    python -m benchmarks.train_throughput --batch 4096 --stages --set recipe=vla_ablation \
        algo=grpo sage.align=true
"""

from __future__ import annotations

import argparse
import functools
import time

import jax

from benchmarks import report
from benchmarks.env_throughput import env_rate, seconds_per_call
from sage_jax.algos import config, distributed, loop, rollout
from sage_jax.algos.population import Population
from sage_jax.algos.trainer import Trainer
from sage_jax.cache import use_compilation_cache


def training_rate(model: Trainer | Population, repeats: int, mesh=None,
                  warmup: bool = False) -> tuple[float, float]:
    """Control-steps/s of `model.iteration` (or `sft_iteration` with `warmup`) after one
    warm-up (compile) iteration, and that first iteration's seconds (init, compile and run);
    on `mesh` with train.py's shardings when given."""
    population = isinstance(model, Population)
    trainer = model.trainer if population else model
    key = model.keys if population else jax.random.PRNGKey(0)
    start = time.perf_counter()
    if mesh is None:
        step = jax.jit(model.sft_iteration if warmup else model.iteration)
        init = jax.jit(model.init)
    else:
        steps = loop.ShardedSteps.build(model, mesh, key)
        step = steps.sft_iteration if warmup else steps.iteration
        init = steps.init
    runner, _ = step(init(key))
    jax.block_until_ready(runner)
    first = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(repeats):
        runner, metrics = step(runner)
    jax.block_until_ready(metrics)
    steps_per_iteration = (trainer.sft_steps_per_iteration if warmup
                           else trainer.steps_per_iteration) * (model.size if population else 1)
    return steps_per_iteration * repeats / (time.perf_counter() - start), first


def unguided_rollout(trainer: Trainer, runner, k_roll: jax.Array, k_reset: jax.Array):
    """`trainer.collect` without the concept expert, from fresh envs: what the rollout costs
    without it (a profile, not training)."""
    env = trainer.env_for(runner.hyper)
    state = jax.vmap(env.reset)(jax.random.split(k_reset, trainer.cfg.num_envs))
    return rollout.run(env, rollout.sampling(trainer.rl_apply), runner.params, state, k_roll,
                       trainer.rollout_steps)


def stage_seconds(trainer: Trainer, repeats: int) -> dict[str, float]:
    """Seconds of each stage of `trainer.iteration` (module docstring), jitted alone; the
    stages run on one iteration's real inputs, so they cost what they cost inside it."""
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    k_roll, k_reset, k_update = jax.random.split(jax.random.PRNGKey(1), 3)
    collect = jax.jit(trainer.collect)
    samples, update = jax.jit(trainer.batch_of), jax.jit(trainer.update)
    _, traj, last = collect(runner, k_roll, k_reset)
    batch = samples(traj, last["value"])
    stages = {"rollout": (collect, runner, k_roll, k_reset),
              "samples": (samples, traj, last["value"]),
              "update": (update, runner, batch, traj.obs, k_update),
              "iteration": (jax.jit(trainer.iteration), runner)}
    if trainer.guide is not None:
        stages["rollout_unguided"] = (jax.jit(functools.partial(unguided_rollout, trainer)),
                                      runner, k_roll, k_reset)
    return {name: seconds_per_call(fn, *args, repeats=repeats)[0]
            for name, (fn, *args) in stages.items()}


def stage_row(trainer: Trainer, repeats: int) -> dict:
    """The stages' milliseconds per iteration, their shares of the iteration and the env's
    own milliseconds for the rollout's steps (`env_ms`)."""
    seconds = stage_seconds(trainer, repeats)
    steps = trainer.steps_per_iteration
    env, _, _ = env_rate(trainer.env, trainer.cfg.num_envs, trainer.rollout_steps, repeats)
    seconds["env"] = steps / env
    row = {f"{name}_ms": round(1e3 * s, 2) for name, s in seconds.items()}
    row |= {f"{name}_share": round(s / seconds["iteration"], 3) for name, s in seconds.items()
            if name != "iteration"}
    return row | {"train_steps_per_s": round(steps / seconds["iteration"]),
                  "env_steps_per_s": round(env)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", nargs="+", type=int, default=[64])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--devices", type=int, default=None, help="mesh size (as train.py)")
    parser.add_argument("--warmup", action="store_true", help="time the SFT warm-up's iteration")
    parser.add_argument("--members", nargs="+", type=int, default=[1],
                        help="population sizes sharing each batch (1: one run)")
    parser.add_argument("--stages", action="store_true",
                        help="time the RL iteration's stages one by one (one run, no mesh)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if args.stages and (args.devices is not None or args.members != [1] or args.warmup):
        parser.error("--stages times one run's RL iteration: leave out --devices, --members "
                     "and --warmup")
    rows = []
    for batch in args.batch:
        for members in args.members:
            phase = "warmup=sft" if args.warmup else "warmup=none"
            sweep = [f"sweep.seeds={members}"] if members > 1 else []
            # at least one iteration at any B (the count sets no rate measured here)
            resolved = config.resolved([f"num_envs={batch}", phase, "total_steps=1000000000",
                                        *sweep, *args.set])
            use_compilation_cache(resolved["cache_dir"])
            mesh = None if args.devices is None else distributed.make_mesh(args.devices)
            cfg = config.from_mapping(resolved)
            model = Population(cfg, mesh) if members > 1 else Trainer(cfg, mesh)
            if args.stages:
                row = {"batch": batch, "overrides": args.set, "algo": cfg.algo.name,
                       **stage_row(model, args.repeats), "device": jax.devices()[0].device_kind}
                report.emit(rows, row)
                continue
            train, first = training_rate(model, args.repeats, mesh, args.warmup)
            trainer = model.trainer if members > 1 else model
            horizon = trainer.env.config.episode_steps if args.warmup else trainer.rollout_steps
            env, _, _ = env_rate(trainer.env, batch, horizon, args.repeats)
            row = {"batch": batch, "members": members, "devices": args.devices,
                   "overrides": args.set, "algo": "sft" if args.warmup else cfg.algo.name,
                   "train_steps_per_s": round(train), "env_steps_per_s": round(env),
                   "ratio": round(train / env, 3), "first_iteration_s": round(first, 1),
                   "device": jax.devices()[0].device_kind}
            report.emit(rows, row)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
