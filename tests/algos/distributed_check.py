"""Run by test_distributed.py in a fresh process with 4 forced host devices (XLA_FLAGS must be
set before JAX starts): one iteration on 4 devices against 1, the batch shardings, and a
resume across device counts. Prints one JSON object."""

import dataclasses
import json
import pathlib
import sys

import jax
import numpy as np
from jax.sharding import PartitionSpec

from sage_jax.algos import distributed, grpo, loop, ppo, sft
from sage_jax.algos.trainer import TrainConfig, Trainer

jax.config.update("jax_compilation_cache_dir", sys.argv[2])


def config(algo: str, warmup: str = "none") -> TrainConfig:
    return TrainConfig(algo=algo, warmup=warmup, num_envs=8, total_steps=4 * 8 * 10,
                       env={"episode_steps": 10},
                       ppo=ppo.PPOConfig(rollout_steps=10, epochs=1, minibatches=2),
                       grpo=grpo.GRPOConfig(group_size=2, epochs=1, minibatches=2),
                       sft=sft.SFTConfig(iterations=2, epochs=1, minibatches=2))


def one_iteration(cfg: TrainConfig, devices: int):
    mesh = distributed.make_mesh(devices)
    trainer = Trainer(cfg, mesh)
    key = jax.random.PRNGKey(0)
    shardings = distributed.runner_shardings(jax.eval_shape(trainer.init, key), mesh)
    runner = jax.jit(trainer.init, out_shardings=shardings)(key)
    step = jax.jit(trainer.iteration, out_shardings=(shardings, distributed.replicated(mesh)))
    runner, metrics = step(runner)
    return runner, metrics


def max_difference(a, b) -> float:
    diffs = jax.tree.map(lambda x, y: float(np.max(np.abs(np.asarray(x, np.float64)
                                                           - np.asarray(y, np.float64)))
                                            / (1.0 + np.max(np.abs(np.asarray(y, np.float64))))),
                         a, b)
    return max(jax.tree.leaves(diffs))


out = {"devices": jax.device_count()}
for algo in ("ppo", "grpo"):
    one, m1 = one_iteration(config(algo), 1)
    four, m4 = one_iteration(config(algo), 4)
    out[algo] = {"params": max_difference(four.params, one.params),
                 "metrics": max_difference({k: m4[k] for k in m1}, m1),
                 "envs_along_data": all(x.sharding.spec == PartitionSpec(distributed.DATA)
                                        and len(x.sharding.device_set) == 4
                                        and x.addressable_shards[0].data.shape[0] == 2
                                        for x in jax.tree.leaves(four.env_state)),
                 "params_replicated": all(x.sharding.is_fully_replicated
                                          for x in jax.tree.leaves((four.params,
                                                                    four.opt_state)))}

tmp = pathlib.Path(sys.argv[1])
cfg = config("grpo", warmup="sft")
whole = loop.run(cfg, tmp / "whole", {}, checkpoint_every=1, progress=False, plot=False,
                 devices=1)
loop.run(cfg, tmp / "cut", {}, checkpoint_every=1, max_iterations=3, progress=False,
         plot=False, devices=4)
# Back on one device: the same functions as `whole` (the compilation cache serves them).
resumed = loop.run(cfg, tmp / "cut", {}, resume=True, checkpoint_every=1, progress=False,
                   plot=False, devices=1)
out["resume"] = {"iterations": [r["iteration"] for r in resumed],
                 "max_rel_diff": max(abs(a[k] - b[k]) / (1.0 + abs(a[k]))
                                     for a, b in zip(whole, resumed, strict=True) for k in a
                                     if k != "steps_per_s" and a[k] is not None)}
for name, (num_envs, group_size) in {"indivisible": (6, 2), "straddling": (8, 4)}.items():
    try:
        bad = dataclasses.replace(config("grpo"), num_envs=num_envs,
                                  grpo=grpo.GRPOConfig(group_size=group_size))
        Trainer(bad, distributed.make_mesh(4))
        out[name] = "accepted"
    except ValueError as e:
        out[name] = str(e)
print(json.dumps(out))
