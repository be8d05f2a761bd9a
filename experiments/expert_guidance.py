"""How far the concept expert's instance is from the simulator's, in the terms the guidance
uses: on B fresh episodes of a task (camera at the env's default resolution), each true grasp
of G_set against the nearest estimated grasp (mm), the joint axis direction (degrees), its
origin (mm, revolute joints), the joint range and P_k^0 (% of the true range) and whether the
part's concept class is the true one; with `--fit-steps`, of the instance fitted to the points
(`sage.fit_steps`); with `--path class`, of the class path's generic part (`sage.path`). Also
the time of one batched instance (`instance_ms`), which the guide spends on every env step.

    python -m experiments.expert_guidance --expert experiments/results/expert_cpu32 \\
        --tasks drawer door --batch 256
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import report
from sage_jax import tasks
from sage_jax.cache import use_compilation_cache
from sage_jax.concepts import classes
from sage_jax.expert.concept_expert import PATHS, ConceptExpert
from sage_jax.expert.fit import FitConfig
from sage_jax.expert.tracker import TrackerConfig
from sage_jax.guidance.guide import guided_grasps


def estimate(expert: ConceptExpert, points: jax.Array) -> jax.Array:
    """The expert's estimate [E] from a first-frame cloud [N, 3]: the head's, fitted to the
    points when the expert fits."""
    return expert.fit(expert.instance(points)[0], points)


def instance_errors(env, expert: ConceptExpert, keys: jax.Array) -> dict[str, np.ndarray]:
    """Per episode [B]: the errors of the expert's instance (P_s, G_set, P_k^0) at reset."""
    def one(key):
        state = env.reset(key)
        info = state.info
        own = estimate(expert, state.obs["object_points"])
        guide = expert.guide(env.blueprint, own, jnp.float32(0.0), info.params, info.p_s,
                             info.q0)
        true_g = guided_grasps(info.guide, info.q0)
        est_g = guided_grasps(guide.replace(q=guide.q0, tracked=jnp.asarray(True)), info.q0)
        gaps = jnp.linalg.norm(true_g.pos[:, None] - est_g.pos[None], axis=-1)
        span = info.p_s.joint_range[1] - info.p_s.joint_range[0]
        cos = jnp.clip(jnp.dot(guide.p_s.axis_dir, info.p_s.axis_dir), -1.0, 1.0)
        same_class = (classes.class_of(guide.p_s) == classes.class_of(info.p_s))
        return {"grasp_mm": 1000 * jnp.mean(jnp.min(gaps, axis=1)),
                "class_correct": same_class.astype(jnp.float32),
                "axis_deg": jnp.degrees(jnp.arccos(cos)),
                "origin_mm": 1000 * jnp.linalg.norm(guide.p_s.axis_origin
                                                    - info.p_s.axis_origin),
                "range_pct": 100 * jnp.abs(guide.p_s.joint_range[1] - info.p_s.joint_range[1])
                / span,
                "q0_pct": 100 * jnp.abs(guide.q0 - info.q0) / span,
                "visible": info.object_visible}

    return jax.device_get(jax.jit(jax.vmap(one))(keys))


def instance_seconds(env, expert: ConceptExpert, keys: jax.Array, repeats: int = 5) -> float:
    """Median wall time (s) of the expert's instance (head, and fit if any) on B first-frame
    clouds, compiled, one jitted call; what the guide adds to each batched env step."""
    points = jax.jit(jax.vmap(lambda k: env.reset(k).obs["object_points"]))(keys)
    instance = jax.jit(jax.vmap(lambda x: estimate(expert, x)))
    jax.block_until_ready(instance(points))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(instance(points))
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--expert", required=True, help="a pretrain checkpoint directory")
    parser.add_argument("--tasks", nargs="+", default=["drawer"])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fit-steps", type=int, default=0,
                        help="fit the instance to the points first (expert/fit.py)")
    parser.add_argument("--path", default="auto", choices=PATHS,
                        help="the task's concept or its concept class (sage.path)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    use_compilation_cache()
    rows = []
    for name in args.tasks:
        env = tasks.make(name, camera=True)
        expert = ConceptExpert(args.expert, env.blueprint.name, "estimated", TrackerConfig(),
                               FitConfig(steps=args.fit_steps), args.path)
        keys = jax.random.split(jax.random.PRNGKey(args.seed), args.batch)
        errors = instance_errors(env, expert, keys)
        seen = errors.pop("visible") > 0
        row = {"task": name, "path": expert.path, "batch": args.batch, "seed": args.seed,
               "fit_steps": args.fit_steps,
               "part_in_view": float(seen.mean()),
               **{k: float(np.mean(v[seen])) for k, v in errors.items()},
               **{f"{k}_median": float(np.median(v[seen])) for k, v in errors.items()},
               "instance_ms": 1000 * instance_seconds(env, expert, keys),
               "device": jax.devices()[0].device_kind}
        report.emit(rows, row)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
