"""Env throughput: control-steps/s of a task's env (default `drawer`; reset/step/autoreset,
random actions) beside bare `mjx.step` physics replaying the same actuator targets on the same
model with the same substeps, in the same run; with and without the camera (staged tasks:
without).

    python -m benchmarks.env_throughput --batch 64 256 1024           # CPU
    python -m benchmarks.env_throughput --batch 4096 16384 32768      # GPU
    python -m benchmarks.env_throughput --tasks drawer pick_can move_near --camera off
    # one process per task on one GPU: compiles overlap, timings take turns
    for t in drawer pick_can; do python -m benchmarks.env_throughput --tasks $t --lock L & done
"""

from __future__ import annotations

import argparse
import time

import jax

from benchmarks import report
from sage_jax import tasks
from sage_jax.cache import use_compilation_cache
from sage_jax.sim import mjx  # quiet: sage_jax.sim imports it without the warp lines


def seconds_per_call(fn, *args, repeats: int, lock: str | None = None) -> tuple[float, object]:
    """Seconds per call of fn after one warm-up call, and the last call's output (computed:
    nothing is left running). A jitted fn is compiled first; the warm-up and timed calls run
    holding `lock` (report.exclusive), so processes sharing a device compile side by side and
    time one at a time."""
    if hasattr(fn, "lower"):
        fn = fn.lower(*args).compile()
    with report.exclusive(lock):
        out = jax.block_until_ready(fn(*args))
        start = time.perf_counter()
        for _ in range(repeats):
            out = fn(*args)
        jax.block_until_ready(out)
        return (time.perf_counter() - start) / repeats, out


def env_rate(env, batch: int, steps: int, repeats: int, lock: str | None = None
             ) -> tuple[float, jax.Array, object]:
    """Control-steps/s of jit(scan(vmap(env.step))) with random actions; also the actuator
    targets it applied [T, B, nu] and the start state, for the physics replay."""
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))

    @jax.jit
    def run(state, key):
        def body(carry, _):
            s, k = carry
            k, sub = jax.random.split(k)
            a = jax.random.uniform(sub, (batch, env.action_size), minval=-1, maxval=1)
            s = jax.vmap(env.step)(s, a)
            return (s, k), s.data.ctrl

        (state, _), ctrls = jax.lax.scan(body, (state, key), None, length=steps)
        return state, ctrls

    seconds, (_, ctrls) = seconds_per_call(run, state, jax.random.PRNGKey(1), repeats=repeats,
                                           lock=lock)
    return batch * steps / seconds, ctrls, state


def physics_rate(env, state, ctrls: jax.Array, repeats: int, lock: str | None = None) -> float:
    """Control-steps/s of bare mjx.step replaying the env's own actuator targets [T, B, nu]
    from the same start: the same model, per-env fields, substeps and trajectory (so the
    solver works as hard), with no action mapping, reward, observation, bookkeeping or reset."""
    substeps = env.config.substeps
    steps, batch = ctrls.shape[:2]

    @jax.jit
    def run(fields, data, ctrls):
        def one(f, d, c):
            m = f.apply(env.mjx_model)

            def control_step(d, ctrl):
                d = jax.lax.fori_loop(0, substeps, lambda _, x: mjx.step(m, x),
                                      d.replace(ctrl=ctrl))
                return d, None

            return jax.lax.scan(control_step, d, c)[0]

        return jax.vmap(one, in_axes=(0, 0, 1))(fields, data, ctrls)

    seconds, _ = seconds_per_call(run, state.info.fields, state.data, ctrls, repeats=repeats,
                                  lock=lock)
    return batch * steps / seconds


def type_value(text: str):
    """'4' -> 4, '0.01' -> 0.01, 'true' -> True, else the text."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, nargs="+", default=[64, 256, 1024])
    parser.add_argument("--steps", type=int, default=20, help="control steps per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tasks", nargs="+", default=["drawer"])
    parser.add_argument("--camera", choices=["off", "on", "both"], default="both")
    parser.add_argument("--json", default=None, help="write the rows to this file")
    parser.add_argument("--lock", default=None, metavar="FILE",
                        help="time while holding this file's lock (several processes, one GPU)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="env settings, e.g. sim_dt=0.0125 ls_iterations=4")
    args = parser.parse_args()
    use_compilation_cache()
    device = jax.devices()[0].device_kind
    overrides = {k: type_value(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    rows = []
    cams = {"off": [False], "on": [True], "both": [False, True]}[args.camera]
    for name, camera in ((n, c) for n in args.tasks for c in cams):
        if camera and name in tasks.STAGED_TASKS:
            continue  # no camera on staged tasks yet
        env = tasks.make(name, camera=camera, **overrides)
        for batch in args.batch:
            full, ctrls, start = env_rate(env, batch, args.steps, args.repeats, args.lock)
            bare = physics_rate(env, start, ctrls, args.repeats, args.lock)
            row = {"device": device, "task": name, "camera": camera, "batch": batch,
                   **overrides, "substeps": env.config.substeps,
                   "env_steps_per_s": round(full), "physics_steps_per_s": round(bare),
                   "ratio": round(full / bare, 3)}
            report.emit(rows, row)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
