"""Where the scripted expert's hand first runs into the object: per task, B instances of one
episode each, the first control step at which a hand geom (palm, wrist, a finger) penetrates an
object geom by more than `--depth`, which pair it is, and how far the TCP still was from the
grasp it was reaching for; then the pairs counted over the instances.

    python -m experiments.expert_contacts --contacts full --batch 16 --tasks kitchen_pot laptop
"""

from __future__ import annotations

import argparse
import collections

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from benchmarks import report
from sage_jax import tasks
from sage_jax.algos import demos
from sage_jax.cache import use_compilation_cache
from sage_jax.sim import physics
from sage_jax.sim.mjcf import HAND_GEOMS


def contacts_of(data):
    """The contact arrays of an MJX data (`_impl.contact` from mujoco 4, `contact` before)."""
    return getattr(data, "_impl", data).contact


def geom_names(mj: mujoco.MjModel) -> list[str]:
    """Every geom's name, by id ('' where it has none)."""
    return [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(mj.ngeom)]


def episode_contacts(env, keys: jax.Array, hand_ids: np.ndarray, steps: int):
    """Roll the expert out from `keys` [B]; per step and env the deepest hand-object contact:
    its depth [T, B] (m, > 0 penetrating), geom pair [T, B, 2], the TCP's distance to the
    nearest grasp [T, B] and the latched success [T, B]."""
    expert = demos.scripted_expert(env)
    hand = jnp.asarray(hand_ids)

    def deepest(data):
        c = contacts_of(data)
        in_hand1, in_hand2 = jnp.isin(c.geom1, hand), jnp.isin(c.geom2, hand)
        depth = jnp.where(in_hand1 ^ in_hand2, -c.dist, -jnp.inf)  # hand against not-hand
        i = jnp.argmax(depth)
        return depth[i], jnp.stack([c.geom1[i], c.geom2[i]])

    def step(state, _):
        state = jax.vmap(env.step)(state, jax.vmap(expert.act)(state))
        depth, pair = jax.vmap(deepest)(state.data)
        tcp, _ = jax.vmap(env.tcp_pose)(state.data)
        grasp, _ = jax.vmap(env.nearest_grasp)(state.data, state.info)
        return state, (depth, pair, jnp.linalg.norm(tcp - grasp, axis=-1),
                       state.metrics["episode_success"])

    @jax.jit
    def run(keys):
        state = jax.vmap(env.reset)(keys)
        return jax.lax.scan(step, state, None, length=steps)[1]

    return jax.tree.map(np.asarray, run(keys))


def first_contacts(env, names: list[str], batch: int, seed: int, depth_m: float,
                   steps: int | None = None) -> list[dict]:
    """Per instance, over `steps` control steps (an episode by default): its success and its
    first penetration deeper than `depth_m` (None if none): step, hand geom, object geom,
    depth (mm), the TCP's distance to the grasp (mm)."""
    if physics.resolve(env.config.impl) != "jax":
        raise ValueError("expert_contacts reads MJX's contact arrays, which the C engine does "
                         "not fill: build the env with impl='jax'")
    hand_ids = np.array([names.index(n) for n in HAND_GEOMS])
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    depth, pair, to_grasp, success = episode_contacts(env, keys, hand_ids,
                                                      steps or env.config.episode_steps)
    rows = []
    for b in range(batch):
        hits = np.flatnonzero(depth[:, b] > depth_m)
        first = None
        if hits.size:
            t = int(hits[0])
            g1, g2 = (names[i] for i in pair[t, b])
            hand, other = (g1, g2) if g1 in HAND_GEOMS else (g2, g1)
            first = {"step": t, "hand": hand, "object": other,
                     "depth_mm": round(float(depth[t, b]) * 1e3, 1),
                     "tcp_to_grasp_mm": round(float(to_grasp[t, b]) * 1e3)}
        rows.append({"success": bool(success[-1, b]), "first": first})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["kitchen_pot", "kettle", "laptop"])
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--contacts", default="full", help="env.contacts: minimal or full")
    parser.add_argument("--gripper", default="binary", help="env.gripper: binary or position")
    parser.add_argument("--depth", type=float, default=0.001,
                        help="penetration (m) that counts as running into the object")
    parser.add_argument("--json", default=None, help="write the rows to this file")
    args = parser.parse_args()
    use_compilation_cache()
    rows = []
    for name in args.tasks:
        env = tasks.make(name, contacts=args.contacts, gripper=args.gripper, impl="jax")
        instances = first_contacts(env, geom_names(env.mj_model), args.batch, args.seed,
                                   args.depth)
        pairs = collections.Counter(f"{r['first']['hand']}-{r['first']['object']}"
                                    for r in instances if r["first"])
        report.emit(rows, {
            "task": name, "contacts": args.contacts, "gripper": args.gripper,
            "batch": args.batch, "seed": args.seed,
            "success": float(np.mean([r["success"] for r in instances])),
            "first_contact_pairs": dict(pairs.most_common()),
            "median_tcp_to_grasp_mm": float(np.median(
                [r["first"]["tcp_to_grasp_mm"] for r in instances if r["first"]] or [np.nan])),
            "instances": instances, "device": jax.devices()[0].device_kind})
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
