"""Imitation benchmark: how closely each student fits the scripted expert's actions offline.
Demonstrations of fresh episodes (β = 1: the expert acts, with its SFT noise), then `--steps`
Adam steps of the SFT loss on them; the action MSE on those demonstrations and on demonstrations
of other episodes, every `--every` steps. A student whose held-out error stays high cannot see
what the expert acts on; one that fits offline but not in the warm-up is under-trained online.

    python -m benchmarks.vla_imitation --task drawer --envs 64 --episodes 4 --steps 2000 \
        --students state vla vla_camera --json benchmarks/results/vla_imitation_cpu.json
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import optax

from benchmarks.learning import resolved_config
from sage_jax.algos import loop, sft
from sage_jax.algos.trainer import Trainer
from sage_jax.policy import state_policy

STUDENTS = {"state": ["policy.kind=state"], "vla": ["policy.kind=vla"],
            "vla_camera": ["policy.kind=vla", "env.camera=true"]}


def demonstrations(trainer: Trainer, params: dict, key: jax.Array, episodes: int) -> sft.Demo:
    """`episodes` episodes of every env with the expert acting, flattened to [N, ...]."""
    cfg = trainer.cfg

    @jax.jit
    def episode(k):
        k_reset, k_roll = jax.random.split(k)
        state = jax.vmap(trainer.env.reset)(jax.random.split(k_reset, cfg.num_envs))
        _, demo = sft.collect(trainer.env, trainer.expert, trainer.apply, params, state, k_roll,
                              trainer.env.config.episode_steps, jnp.float32(1.0),
                              cfg.sft.expert_noise, cfg.ppo.gamma)
        return jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), demo)

    parts = [episode(k) for k in jax.random.split(key, episodes)]
    return jax.tree.map(lambda *x: jnp.concatenate(x), *parts)


def fit(trainer: Trainer, params: dict, train: sft.Demo, held_out: sft.Demo, steps: int,
        batch: int, every: int, key: jax.Array) -> list[dict]:
    """Adam (the SFT learning rate) on minibatches of `train`; the action MSE on as many of its
    rows as `held_out` has, and on `held_out`, every `every` steps."""
    optimizer = optax.adam(trainer.cfg.sft.learning_rate)
    opt_state = optimizer.init(params)
    rows_in_train = train.label.shape[0]

    @jax.jit
    def step(p, s, k):
        idx = jax.random.randint(k, (batch,), 0, rows_in_train)
        minibatch = jax.tree.map(lambda x: x[idx], train)
        grads, _ = jax.grad(sft.sft_loss, has_aux=True)(p, trainer.apply, minibatch)
        updates, s = optimizer.update(grads, s, p)
        return optax.apply_updates(p, updates), s

    @jax.jit
    def action_mse(p, demo):
        dist, _ = trainer.apply(p, demo.obs)
        return jnp.mean((dist.mean - demo.label) ** 2)

    probe = jax.tree.map(lambda x: x[:held_out.label.shape[0]], train)
    rows = []
    for i in range(steps + 1):
        if i % every == 0:
            rows.append({"step": i, "train_mse": float(action_mse(params, probe)),
                         "held_out_mse": float(action_mse(params, held_out))})
        if i < steps:
            params, opt_state = step(params, opt_state, jax.random.fold_in(key, i))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drawer")
    parser.add_argument("--students", nargs="+", default=list(STUDENTS), choices=list(STUDENTS))
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=4, help="training episodes per env")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--every", type=int, default=250)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    results = []
    for student in args.students:
        resolved = resolved_config([f"task={args.task}", f"seed={args.seed}",
                                    f"num_envs={args.envs}", *STUDENTS[student], *args.set])
        jax.config.update("jax_compilation_cache_dir", resolved["cache_dir"])
        start = time.perf_counter()
        trainer = Trainer(loop.train_config(resolved))
        k_init, k_train, k_held, k_fit = jax.random.split(jax.random.PRNGKey(args.seed), 4)
        params = trainer.init(k_init).params
        train = demonstrations(trainer, params, k_train, args.episodes)
        held_out = demonstrations(trainer, params, k_held, 1)
        params = state_policy.update_obs_norm(params, train.obs)
        curve = fit(trainer, params, train, held_out, args.steps, args.batch, args.every, k_fit)
        row = {"student": student, "task": args.task, "overrides": STUDENTS[student] + args.set,
               "demonstrations": int(train.label.shape[0]), "curve": curve,
               "final_train_mse": curve[-1]["train_mse"],
               "final_held_out_mse": curve[-1]["held_out_mse"],
               "seconds": time.perf_counter() - start, "device": jax.devices()[0].device_kind}
        results.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "curve"}), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
