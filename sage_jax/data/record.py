"""Record a policy's episodes into a dataset (docs/datasets.md):

    python -m sage_jax.data.record task=drawer policy=expert noise=0.3 episodes=500 out=data/x
    python -m sage_jax.data.record run=runs/<id> noise=0.1 episodes=256 out=data/y

`policy` is the scripted expert (`expert`), uniform random actions (`random`) or, with `run=`,
a trained run's mean action (guided by its concept expert, if it has one); `noise` adds
N(0, noise²) to every action (clipped to [-1, 1]). Each rollout is one episode of
`env.episode_steps` control steps from a fresh random instance; `num_envs` rollouts are
recorded side by side per shard, and the last shard keeps only the episodes asked for.
"""

from __future__ import annotations

import dataclasses
import datetime
import sys

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax import tasks
from sage_jax.algos import loop, rollout
from sage_jax.algos.rollout import GuideFn, Policy
from sage_jax.cache import use_compilation_cache
from sage_jax.io import dataset
from sage_jax.io.checkpoint import CheckpointError
from sage_jax.sim.env import ArticulationEnv, State

POLICIES = loop.REFERENCE_POLICIES
DEFAULTS = {"task": "drawer", "policy": "expert", "run": "", "noise": "0", "episodes": "64",
            "num_envs": "64", "seed": "0", "out": ""}


def noisy(policy: Policy, noise: float) -> Policy:
    """`policy` with N(0, noise²) added to its actions, clipped to [-1, 1]."""
    if noise == 0:
        return policy

    def decide(params, state: State, key: jax.Array) -> dict[str, jax.Array]:
        k_policy, k_noise = jax.random.split(key)
        decision = policy(params, state, k_policy)
        action = decision["action"]
        action = jnp.clip(action + noise * jax.random.normal(k_noise, action.shape), -1, 1)
        return {**decision, "action": action}
    return decide


def concept_step(env: ArticulationEnv, post: State) -> dict[str, jax.Array]:
    """What R_AC is computed from at one env's post-step state: the TCP pose, P_k^t and P_k^0,
    the joint range and the grasp set G_set at P_k^t; {name: [...]}."""
    tcp_pos, tcp_quat = env.tcp_pose(post.data)
    grasps = env.grasp_set(post.data, post.info)
    return {"tcp_pos": tcp_pos, "tcp_quat": tcp_quat,
            "q": env.kinematic_params(post.data, post.info).q, "q0": post.info.q0,
            "joint_range": post.info.p_s.joint_range, "grasp_pos": grasps.pos,
            "grasp_quat": grasps.quat}


def recorder(env: ArticulationEnv, policy: Policy, guide: GuideFn | None = None):
    """A jitted `record(keys, params) -> {name: [B, T, ...]}`: one episode per key from fresh
    resets: `obs/*` (acted on), `action`, `reward`, `done`, `truncated`, `next_obs/*` (the
    post-step observation, before any autoreset), `metric/*` (every reward term), `v_star`,
    `kcs_mask` and `concept/*` (`concept_step`)."""
    def record_step(state: State, action: jax.Array, post: State) -> dict[str, jax.Array]:
        return {"next_obs": jax.vmap(env.observe)(post),
                "concept": jax.vmap(lambda s: concept_step(env, s))(post)}

    @jax.jit
    def run(keys: jax.Array, params=None) -> dict[str, jax.Array]:
        state = rollout.start(env, keys, params, guide)
        _, steps, _ = rollout.run(env, policy, params, state, keys[0], env.config.episode_steps,
                                  guide, record_step)
        arrays = {"action": steps.decision["action"], "reward": steps.reward,
                  "done": steps.done, "truncated": steps.truncated, "v_star": steps.v_star,
                  "kcs_mask": steps.kcs_mask,
                  **{f"obs/{k}": v for k, v in steps.obs.items()},
                  **{f"next_obs/{k}": v for k, v in steps.record["next_obs"].items()},
                  **{f"metric/{k}": v for k, v in steps.metrics.items()},
                  **{f"concept/{k}": v for k, v in steps.record["concept"].items()}}
        return {k: jnp.swapaxes(v, 0, 1) for k, v in arrays.items()}  # [T, B] -> [B, T]
    return run


def record(env: ArticulationEnv, policy: Policy, params, out: str, episodes: int,
           num_envs: int, seed: int, meta: dict, guide: GuideFn | None = None):
    """Record `episodes` episodes of `policy` into the dataset folder `out`, `num_envs` at a
    time (shard i from the keys of `fold_in(seed, i)`); returns the folder."""
    run = recorder(env, policy, guide)

    def shards():
        for i, start in enumerate(range(0, episodes, num_envs)):
            keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), i), num_envs)
            arrays = jax.device_get(run(keys, params))
            yield {k: np.asarray(v)[:episodes - start] for k, v in arrays.items()}

    meta = {**meta, "task": env.task.name, "env": dataclasses.asdict(env.config),
            "reward": dataclasses.asdict(env.reward.config), "seed": seed,
            "num_envs": num_envs, "created": datetime.datetime.now().isoformat(timespec="seconds")}
    return dataset.write(out, shards(), meta)


def parse(argv: list[str]) -> dict[str, str]:
    """key=value arguments over DEFAULTS; a bad key or value stops with its name."""
    args = dict(DEFAULTS)
    for item in argv:
        key, sep, value = item.partition("=")
        if not sep or key not in DEFAULTS:
            raise SystemExit(f"record: bad argument '{item}'; allowed keys: {sorted(DEFAULTS)}")
        args[key] = value
    if not args["out"]:
        raise SystemExit("record: out=<folder> is required")
    if not args["run"] and args["policy"] not in POLICIES:
        raise SystemExit(f"record: unknown policy '{args['policy']}'; allowed: {POLICIES} "
                         f"(or run=<run dir>)")
    if not args["run"] and args["task"] not in tasks.names():
        raise SystemExit(f"record: unknown task '{args['task']}'; allowed: {tasks.names()}")
    for key in ("episodes", "num_envs", "seed"):
        if not args[key].isdigit() or (key != "seed" and int(args[key]) < 1):
            raise SystemExit(f"record: {key} must be a whole number"
                             f"{'' if key == 'seed' else ' >= 1'}, got '{args[key]}'")
    try:
        if float(args["noise"]) < 0:
            raise ValueError
    except ValueError:
        raise SystemExit(f"record: noise must be a number >= 0, got '{args['noise']}'") from None
    return args


def main(argv: list[str]) -> None:
    args = parse(argv)
    use_compilation_cache()
    noise = float(args["noise"])
    try:
        env, policy, params, name, guide = loop.acting_policy(args["task"], args["policy"],
                                                              args["run"] or None)
        out = record(env, noisy(policy, noise), params, args["out"], int(args["episodes"]),
                     int(args["num_envs"]), int(args["seed"]),
                     {"policy": name, "run": args["run"], "noise": noise}, guide)
    except (loop.ConfigError, CheckpointError, dataset.DatasetError) as e:
        raise SystemExit(f"record: {e}") from None
    data = dataset.Dataset(out)
    success = data.rollouts()["metric/episode_success"][:, -1]
    print(f"{out}: {data.meta['rollouts']} episodes of {env.task.name} by {name} "
          f"(noise {noise}), {len(data)} steps, success {success.mean():.1%}")


if __name__ == "__main__":
    main(sys.argv[1:])
