"""What free objects cost the physics: control-steps/s (5 substeps of `mjx.step`, vmapped) of
the drawer scene at the articulated tasks' solver, at the free-object solver
(`free_objects.SOLVER`), and with one and with all four free objects on the table, in one run.

    python -m benchmarks.free_object_cost --batch 64 256          # CPU
    python -m benchmarks.free_object_cost --batch 4096 16384      # GPU
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from benchmarks import report
from benchmarks.env_throughput import seconds_per_call
from sage_jax.cache import use_compilation_cache
from sage_jax.concepts import free_objects as fo
from sage_jax.concepts import library
from sage_jax.sim import (
    mjcf,
    mjx,  # quiet: sage_jax.sim imports it without the warp lines
)

SUBSTEPS = 5


def scene(objects: tuple[str, ...], iterations: int, ls_iterations: int) -> mjx.Model:
    """The drawer scene's nominal instance with `objects` side by side on the table."""
    drawer = library.get("prismatic_drawer")
    free = tuple(fo.FREE_OBJECTS[name] for name in objects)
    params = []
    for i, obj in enumerate(free):
        p = obj.sample(jax.random.PRNGKey(i))
        p["pose"]["x"], p["pose"]["y"] = jnp.float32(0.3), jnp.float32(-0.3 + 0.16 * i)
        params.append(p)
    mj = mjcf.free_object_model(free, tuple(params), (drawer.template,),
                                (drawer.layout(mjcf.mid_params(drawer)),), iterations,
                                ls_iterations)
    return mjx.put_model(mj)


def rate(model: mjx.Model, batch: int, steps: int, repeats: int) -> float:
    """Control-steps/s of `steps` control steps of B envs, the hand driven to random targets."""
    hand = jax.random.uniform(jax.random.PRNGKey(0), (steps, batch, 3), minval=-0.1, maxval=0.1)
    data = jax.vmap(lambda _: mjx.make_data(model))(jnp.arange(batch))

    @jax.jit
    def run(data, targets):
        def control_step(d, target):
            d = d.replace(ctrl=d.ctrl.at[:, :3].set(target))
            step = jax.vmap(lambda x: mjx.step(model, x))
            return jax.lax.fori_loop(0, SUBSTEPS, lambda _, x: step(x), d), None

        return jax.lax.scan(control_step, data, targets)[0]

    seconds, _ = seconds_per_call(run, data, hand, repeats=repeats)
    return batch * steps / seconds


SETTINGS = (("drawer, articulated solver", (), 2, 6),
            ("drawer, free-object solver", (), fo.SOLVER["solver_iterations"],
             fo.SOLVER["ls_iterations"]),
            ("drawer + cube", ("cube",), fo.SOLVER["solver_iterations"],
             fo.SOLVER["ls_iterations"]),
            ("drawer + cube, can, bowl, stapler", tuple(sorted(fo.FREE_OBJECTS)),
             fo.SOLVER["solver_iterations"], fo.SOLVER["ls_iterations"]))


def main(argv: list[str] | None = None) -> list[dict]:
    """Print one JSON row per (batch, setting) and save them with --json."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch", type=int, nargs="+", default=[64])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    use_compilation_cache()
    device = jax.devices()[0].device_kind
    machine = report.cpu_model() if jax.default_backend() == "cpu" else device
    rows: list[dict] = []
    for batch in args.batch:
        base = None
        for name, objects, iterations, ls in SETTINGS:
            steps_per_s = rate(scene(objects, iterations, ls), batch, args.steps, args.repeats)
            base = base or steps_per_s
            report.emit(rows, {"machine": machine, "batch": batch, "scene": name,
                               "iterations": iterations, "ls_iterations": ls,
                               "control_steps_per_s": round(steps_per_s),
                               "vs_first": round(steps_per_s / base, 3)})
    report.save(rows, args.json)
    return rows


if __name__ == "__main__":
    main()
