"""Training throughput against env-only throughput at the same B, in one run: control-steps/s
of a full jitted RL iteration (rollout + advantages + minibatch epochs) of train.py's config,
beside the env alone stepping random actions for as many steps (benchmarks/env_throughput.py).
`--devices N` runs the iteration as train.py does, on a data-parallel mesh of N devices (the
batch is the total over them); without it, plain jit on the default device. `--warmup` times
the SFT warm-up's iteration instead (expert-labelled episodes + `sft.epochs` of updates).
`--members M` times a sweep's population of M members sharing the batch (num_envs / M envs
each, one program `vmap`ped over them) instead of one run; rows carry the first iteration's
seconds (compile included) too.

    python -m benchmarks.train_throughput --batch 4096 16384 32768 --set algo=grpo
    python -m benchmarks.train_throughput --batch 16384 --members 1 16 --set algo=ppo task=door
    python -m benchmarks.train_throughput --batch 16384 --devices 1
    python -m benchmarks.train_throughput --batch 1024 --warmup --set sft.epochs=32
"""

from __future__ import annotations

import argparse
import time

import jax

from benchmarks import report
from benchmarks.env_throughput import env_rate
from sage_jax.algos import config, distributed, loop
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", nargs="+", type=int, default=[64])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--devices", type=int, default=None, help="mesh size (as train.py)")
    parser.add_argument("--warmup", action="store_true", help="time the SFT warm-up's iteration")
    parser.add_argument("--members", nargs="+", type=int, default=[1],
                        help="population sizes sharing each batch (1: one run)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for batch in args.batch:
        for members in args.members:
            phase = "warmup=sft" if args.warmup else "warmup=none"
            sweep = [f"sweep.seeds={members}"] if members > 1 else []
            resolved = config.resolved([f"num_envs={batch}", phase, *sweep, *args.set])
            use_compilation_cache(resolved["cache_dir"])
            mesh = None if args.devices is None else distributed.make_mesh(args.devices)
            cfg = config.from_mapping(resolved)
            model = Population(cfg, mesh) if members > 1 else Trainer(cfg, mesh)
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
