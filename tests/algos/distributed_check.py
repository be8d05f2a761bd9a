"""Run by test_distributed.py in a fresh process with 4 forced host devices (XLA_FLAGS must be
set before JAX starts): one PPO iteration on 4 devices against 1, the batch shardings, and a
GRPO run after its warm-up cut on 4 devices and resumed on 1 against the same run on 1, and a
sweep's population of 4 members split over 4 devices against 1. Prints one JSON object."""

import dataclasses
import json
import pathlib
import sys

import jax
import numpy as np
from jax.sharding import PartitionSpec

from sage_jax.algos import distributed, loop
from sage_jax.algos.config import (
    GRPOConfig,
    PPOConfig,
    RunConfig,
    SFTConfig,
    SweepConfig,
    TrainConfig,
)
from sage_jax.algos.population import Population
from sage_jax.algos.trainer import Trainer
from sage_jax.io import checkpoint
from sage_jax.sim.env import EnvConfig

jax.config.update("jax_compilation_cache_dir", sys.argv[2])
KEY = jax.random.PRNGKey(0)


def config(algo: str, warmup: str = "none", **run) -> TrainConfig:
    algos = {"ppo": PPOConfig(rollout_steps=10, epochs=1, minibatches=2),
             "grpo": GRPOConfig(group_size=2, epochs=1, minibatches=2)}
    return TrainConfig(algo=algos[algo], warmup=warmup, num_envs=8, total_steps=4 * 8 * 10,
                       env=EnvConfig(episode_steps=10),
                       sft=SFTConfig(iterations=2, epochs=1, minibatches=2),
                       run=RunConfig(checkpoint_every=1, rollout_log_every=0, **run))


def steps_on(cfg: TrainConfig, devices: int) -> loop.ShardedSteps:
    """The trainer's jitted functions on a mesh of `devices`, as `loop.run` builds them."""
    mesh = distributed.make_mesh(devices)
    return loop.ShardedSteps.build(Trainer(cfg, mesh), mesh, KEY)


def one_iteration(cfg: TrainConfig, devices: int):
    """(runner, metrics) after the first iteration on `devices`."""
    steps = steps_on(cfg, devices)
    return steps.iteration(steps.init(KEY))


def laid_out(runner) -> dict[str, bool]:
    """Whether the env state is split along `data` (2 of the 8 envs on each of the 4 devices)
    and the parameters and optimiser state are replicated."""
    return {"envs_along_data": all(x.sharding.spec == PartitionSpec(distributed.DATA)
                                   and len(x.sharding.device_set) == 4
                                   and x.addressable_shards[0].data.shape[0] == 2
                                   for x in jax.tree.leaves(runner.env_state)),
            "params_replicated": all(x.sharding.is_fully_replicated
                                     for x in jax.tree.leaves((runner.params,
                                                               runner.opt_state)))}


def max_difference(a, b) -> float:
    diffs = jax.tree.map(lambda x, y: float(np.max(np.abs(np.asarray(x, np.float64)
                                                           - np.asarray(y, np.float64)))
                                            / (1.0 + np.max(np.abs(np.asarray(y, np.float64))))),
                         a, b)
    return max(jax.tree.leaves(diffs))


def rows_difference(reference: list[dict], rows: list[dict]) -> float:
    """Largest relative difference of the metric rows from the reference's first ones (the
    timings aside)."""
    return max(abs(a[k] - b[k]) / (1.0 + abs(a[k]))
               for a, b in zip(reference[:len(rows)], rows, strict=True)
               for k in a if k != "steps_per_s" and a[k] is not None)


out = {"devices": jax.device_count()}
one, m1 = one_iteration(config("ppo"), 1)
four, m4 = one_iteration(config("ppo"), 4)
out["ppo"] = {"params": max_difference(four.params, one.params),
              "metrics": max_difference({k: m4[k] for k in m1}, m1), **laid_out(four)}

# GRPO after its SFT warm-up: iterations 0–1 SFT, 2–3 GRPO. The cut runs 0–2 on 4 devices.
tmp = pathlib.Path(sys.argv[1])
cfg = config("grpo", warmup="sft")
whole = loop.run(config("grpo", "sft", devices=1), tmp / "whole", progress=False, plot=False)
cut = loop.run(config("grpo", "sft", devices=4, max_iterations=3), tmp / "cut",
               progress=False, plot=False)
template = steps_on(cfg, 4).init(KEY)
(_, on_one), (_, on_four) = (checkpoint.load(checkpoint.at(tmp / run / "checkpoints", 3),
                                             template) for run in ("whole", "cut"))
out["cut"] = [r["iteration"] for r in cut]
out["grpo"] = {"params": max_difference(on_four.params, on_one.params),
               "metrics": rows_difference(whole, cut), **laid_out(template)}
# Back on one device: the same functions as `whole` (the compilation cache serves them).
resumed = loop.run(config("grpo", "sft", devices=1, resume=str(tmp / "cut")),
                   progress=False, plot=False)
out["resume"] = {"iterations": [r["iteration"] for r in resumed],
                 "max_rel_diff": rows_difference(whole, resumed)}
# A population of 4 members (2 envs each), one member per device, against all on one.
sweep = dataclasses.replace(config("ppo"), sweep=SweepConfig(values=(
    ("reward.sigma", (1.0, 0.1)), ("algo.learning_rate", (3e-4, 1e-3)))))
members = []
for devices in (1, 4):
    mesh = distributed.make_mesh(devices)
    population = Population(sweep, mesh)
    steps = loop.ShardedSteps.build(population, mesh, population.keys)
    members.append(steps.iteration(steps.init(population.keys)))
(one, m1), (four, m4) = members
out["population"] = {
    "params": max_difference(four.params, one.params),
    "metrics": max_difference({k: m4[k] for k in m1}, m1),
    "members_along_data": all(x.addressable_shards[0].data.shape[0] == 1
                              and len(x.sharding.device_set) == 4
                              for x in jax.tree.leaves(four))}
for name, (num_envs, group_size) in {"indivisible": (6, 2), "straddling": (8, 4)}.items():
    try:
        bad = dataclasses.replace(config("grpo"), num_envs=num_envs,
                                  algo=GRPOConfig(group_size=group_size))
        Trainer(bad, distributed.make_mesh(4))
        out[name] = "accepted"
    except ValueError as e:
        out[name] = str(e)
print(json.dumps(out))
