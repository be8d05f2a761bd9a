"""Training throughput against env-only throughput at the same B, in one run: control-steps/s
of a full jitted RL iteration (rollout + advantages + minibatch epochs) of train.py's config,
beside the env alone stepping random actions for as many steps (benchmarks/env_throughput.py).
`--devices N` runs the iteration as train.py does, on a data-parallel mesh of N devices (the
batch is the total over them); without it, plain jit on the default device. `--warmup` times
the SFT warm-up's iteration instead (expert-labelled episodes + `sft.epochs` of updates).

    python -m benchmarks.train_throughput --batch 4096 16384 32768 --set algo=grpo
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
from sage_jax.algos.trainer import Trainer
from sage_jax.cache import use_compilation_cache


def training_rate(trainer: Trainer, repeats: int, mesh=None, warmup: bool = False) -> float:
    """Control-steps/s of `trainer.iteration` (or `sft_iteration` with `warmup`) after one
    warm-up (compile) iteration; on `mesh` with train.py's shardings when given."""
    key = jax.random.PRNGKey(0)
    if mesh is None:
        step = jax.jit(trainer.sft_iteration if warmup else trainer.iteration)
        init = jax.jit(trainer.init)
    else:
        steps = loop.ShardedSteps.build(trainer, mesh, key)
        step = steps.sft_iteration if warmup else steps.iteration
        init = steps.init
    runner, _ = step(init(key))
    jax.block_until_ready(runner)
    start = time.perf_counter()
    for _ in range(repeats):
        runner, metrics = step(runner)
    jax.block_until_ready(metrics)
    steps_per_iteration = (trainer.sft_steps_per_iteration if warmup
                           else trainer.steps_per_iteration)
    return steps_per_iteration * repeats / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", nargs="+", type=int, default=[64])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--devices", type=int, default=None, help="mesh size (as train.py)")
    parser.add_argument("--warmup", action="store_true", help="time the SFT warm-up's iteration")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for batch in args.batch:
        phase = "warmup=sft" if args.warmup else "warmup=none"
        resolved = config.resolved([f"num_envs={batch}", phase, *args.set])
        use_compilation_cache(resolved["cache_dir"])
        mesh = None if args.devices is None else distributed.make_mesh(args.devices)
        trainer = Trainer(config.from_mapping(resolved), mesh)
        train = training_rate(trainer, args.repeats, mesh, args.warmup)
        horizon = trainer.env.config.episode_steps if args.warmup else trainer.rollout_steps
        env, _, _ = env_rate(trainer.env, batch, horizon, args.repeats)
        row = {"batch": batch, "devices": args.devices, "overrides": args.set,
               "algo": "sft" if args.warmup else trainer.cfg.algo.name,
               "train_steps_per_s": round(train), "env_steps_per_s": round(env),
               "ratio": round(train / env, 3),
               "device": jax.devices()[0].device_kind}
        report.emit(rows, row)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
