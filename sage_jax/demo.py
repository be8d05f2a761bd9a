"""Rollout demo of every task: the scripted expert and a random policy, one episode on B random
objects each, with what happened printed (success, return, blow-ups, control-steps/s)."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from sage_jax import tasks
from sage_jax.algos import demos
from sage_jax.cache import use_compilation_cache


def summarise(metrics: dict[str, jax.Array]) -> dict[str, float]:
    """Episode success rate, mean return and blow-up count from per-step metrics [T, B]."""
    return {
        "success": float(jnp.mean(metrics["episode_success"][-1])),
        "return": float(jnp.mean(jnp.sum(metrics["reward"], axis=0))),
        "blowups": int(jnp.sum(metrics["blowup"])),
    }


def run(task_names: list[str], num_envs: int, seed: int) -> list[dict]:
    """Run both policies on every task and print one line each."""
    rows = []
    for name in task_names:
        env = tasks.make(name)
        keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
        for policy, fn in (("scripted expert", demos.expert_policy(demos.scripted_expert(env))),
                           ("random", demos.random_policy(env))):
            rollout = demos.episode_rollout(env, fn)
            jax.block_until_ready(rollout(keys))  # compile
            start = time.perf_counter()
            _, metrics = jax.block_until_ready(rollout(keys))
            elapsed = time.perf_counter() - start
            row = {"task": name, "policy": policy, **summarise(metrics),
                   "steps_per_s": num_envs * env.config.episode_steps / elapsed}
            rows.append(row)
            print(f"{name:>13} | {policy:<15} | '{env.task.instructions[0]}' | success "
                  f"{row['success']:6.1%} | return {row['return']:7.2f} | blow-ups "
                  f"{row['blowups']} | {row['steps_per_s']:8.0f} control-steps/s", flush=True)
    return rows


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=tasks.names())
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    use_compilation_cache()
    run(args.tasks, args.num_envs, args.seed)
