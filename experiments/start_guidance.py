"""What φ_afford (eq. 6) reads at the start of an episode, per task and target part: the
TCP's distance to the nearest grasp of G_set, the pose distance Dist, its orientation term
and φ_afford = exp(−Dist/ρ), averaged over B fresh instances. A part whose grasp sits far off
the start, or at an angle to the hand, starts where the kernel is flat.

    python -m experiments.start_guidance --tasks storage_furniture door drawer --rho 0.1
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax import tasks
from sage_jax.cache import use_compilation_cache
from sage_jax.guidance.rewards import pose_distance


def start_terms(env, keys: jax.Array, rho: float) -> dict[str, np.ndarray]:
    """Per instance [B] (one per key): target part, TCP-to-grasp distance (m), Dist, Dist's
    orientation term and φ_afford at `rho`, all at the episode's first state."""
    config = env.reward.config

    def one(key):
        state = env.reset(key)
        tcp_pos, tcp_quat = env.tcp_pose(state.data)
        grasp_pos, grasp_quat = env.nearest_grasp(state.data, state.info)
        dist = pose_distance(tcp_pos, tcp_quat, grasp_pos, grasp_quat, config.w_p, config.w_q)
        position = pose_distance(tcp_pos, tcp_quat, grasp_pos, grasp_quat, config.w_p, 0.0)
        return {"part": state.info.target, "distance": jnp.linalg.norm(grasp_pos - tcp_pos),
                "dist": dist, "angle_term": dist - position, "phi_afford": jnp.exp(-dist / rho)}

    return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(keys))


def table(names: list[str], batch: int, seed: int, rho: float) -> str:
    """The markdown table of `start_terms`' means, a row per task and target part."""
    out = ["| task | target part | TCP to grasp (m) | Dist | of it, orientation | "
           f"φ_afford (ρ = {rho:g}) |", "| --- | --- | ---: | ---: | ---: | ---: |"]
    for name in names:
        env = tasks.make(name)
        terms = start_terms(env, jax.random.split(jax.random.PRNGKey(seed), batch), rho)
        for part in np.unique(terms["part"]):
            at = terms["part"] == part
            mean = {k: float(np.mean(v[at])) for k, v in terms.items()}
            out.append(f"| {name} | {env.task.instructions[part]} | {mean['distance']:.3f} | "
                       f"{mean['dist']:.3f} | {mean['angle_term']:.3f} | "
                       f"{mean['phi_afford']:.4f} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    """The command line: the table for `--tasks` over `--batch` instances."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["storage_furniture", "door", "drawer"])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rho", type=float, default=0.1, help="φ_afford's kernel width ρ (m)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.tasks) - set(tasks.names()))
    if unknown:
        parser.error(f"unknown task(s) {unknown}; allowed: {tasks.names()}")
    if args.rho <= 0:
        parser.error(f"--rho {args.rho}: give a kernel width > 0")
    use_compilation_cache()
    print(table(args.tasks, args.batch, args.seed, args.rho))


if __name__ == "__main__":
    main()
