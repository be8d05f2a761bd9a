"""Throughput of the offline algorithms' gradient steps: samples/s (transitions drawn per
second) and updates/s of `OfflineTrainer.updates` — a jitted scan of `--updates` steps of
algo=sft or algo=cql on minibatches of `--batch` — on a dataset of `--transitions` random
transitions held on the device (what a recorded one holds; the closed-loop evaluation is not
timed). Rows carry the first call's seconds (compile included) too.

    python -m benchmarks.offline_throughput --algo sft cql --batch 256 1024
    python -m benchmarks.offline_throughput --algo cql --batch 256 --set algo.hidden=[128,128]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from benchmarks import report
from sage_jax.algos import config, offline
from sage_jax.cache import use_compilation_cache


def random_transitions(n: int, obs_sizes: dict[str, int], action_dim: int,
                       key: jax.Array) -> offline.Transitions:
    """`n` transitions of random values with a recorded dataset's shapes (2 grasps)."""
    keys = iter(jax.random.split(key, 32))
    f = lambda *shape: jax.random.normal(next(keys), (n, *shape))  # noqa: E731
    obs = lambda: {k: f(d) for k, d in obs_sizes.items()}  # noqa: E731
    concept = {"tcp_pos": f(3), "tcp_quat": jnp.tile(jnp.array([1.0, 0, 0, 0]), (n, 1)),
               "q": f(), "q0": jnp.zeros(n), "joint_range": jnp.tile(jnp.array([0.0, 0.3]),
                                                                     (n, 1)),
               "grasp_pos": f(2, 3), "grasp_quat": jnp.tile(jnp.array([1.0, 0, 0, 0]),
                                                            (n, 2, 1))}
    flag = lambda p: jax.random.uniform(next(keys), (n,)) < p  # noqa: E731
    return offline.Transitions(obs=obs(), next_obs=obs(), action=jnp.tanh(f(action_dim)),
                               terminal=flag(0.0), final=flag(0.01), success=flag(0.2) * 1.0,
                               episode_success=flag(0.3) * 1.0, v_star=f(3),
                               kcs_mask=flag(0.5), reached=flag(0.3), concept=concept)


def update_rate(trainer: offline.OfflineTrainer, data: offline.Transitions, updates: int,
                repeats: int) -> tuple[float, float]:
    """Updates/s of `trainer.updates` (`updates` steps per call) after a first call, and that
    call's seconds (init, compile and run)."""
    start = time.perf_counter()
    runner = trainer.init(jax.random.PRNGKey(0))
    run = jax.jit(lambda p, o, k: trainer.updates(p, o, data, runner.hyper, k, updates)[:2])
    params, opt_state = run(runner.params, runner.opt_state, runner.key)
    jax.block_until_ready(params)
    first = time.perf_counter() - start
    start = time.perf_counter()
    for i in range(repeats):
        params, opt_state = run(params, opt_state, jax.random.PRNGKey(i))
    jax.block_until_ready(params)
    return updates * repeats / (time.perf_counter() - start), first


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", nargs="+", default=["sft", "cql"],
                        choices=config.OFFLINE_ALGOS)
    parser.add_argument("--batch", nargs="+", type=int, default=[256])
    parser.add_argument("--updates", type=int, default=100, help="gradient steps per call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--transitions", type=int, default=50_000)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for algo in args.algo:
        for batch in args.batch:
            resolved = config.resolved([f"algo={algo}", "data=[unread]",
                                        f"algo.batch_size={batch}", *args.set])
            use_compilation_cache(resolved["cache_dir"])
            trainer = offline.OfflineTrainer(config.from_mapping(resolved))
            sizes = {k: trainer.env.observation_size[k][0]
                     for k in offline.state_policy.STATE_KEYS}
            data = random_transitions(args.transitions, sizes, trainer.action_dim,
                                      jax.random.PRNGKey(1))
            rate, first = update_rate(trainer, data, args.updates, args.repeats)
            report.emit(rows, {"algo": algo, "batch": batch, "overrides": args.set,
                               "updates_per_s": round(rate, 1),
                               "samples_per_s": round(rate * batch),
                               "first_call_s": round(first, 1),
                               "device": jax.devices()[0].device_kind})
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
