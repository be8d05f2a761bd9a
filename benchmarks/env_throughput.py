"""Env throughput: control-steps/s of a task's env (default `drawer`; reset/step/autoreset,
random actions) beside its bare physics (`env.physics`: the substeps of `mjx.step`, or of the C
engine with `--set impl=cpp`) replaying the same actuator targets on the same model, in the
same run; with and without the camera (staged tasks: without).

    python -m benchmarks.env_throughput --batch 64 256 1024           # CPU
    python -m benchmarks.env_throughput --batch 4096 16384 32768      # GPU
    python -m benchmarks.env_throughput --tasks drawer pick_can move_near --camera off --threads 6
    python -m benchmarks.env_throughput --batch 64 256 --camera off --set impl=cpp contacts=full
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import mujoco

from benchmarks import report
from sage_jax import tasks
from sage_jax.cache import use_compilation_cache


def seconds_per_call(fn, *args, repeats: int) -> tuple[float, object]:
    """Seconds per call of a jitted fn after one warm-up (compile) call, and the last call's
    output (computed: nothing is left running)."""
    out = jax.block_until_ready(fn(*args))
    start = time.perf_counter()
    for _ in range(repeats):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - start) / repeats, out


def env_program(env, batch: int, steps: int):
    """jit(scan(vmap(env.step))) over `steps` random actions, and its arguments (start state
    [B], key); it returns the final state and the actuator targets it applied [T, B, nu]."""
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

    return run, (state, jax.random.PRNGKey(1))


def physics_program(env, state, ctrls: jax.Array):
    """The env's bare physics (`env.physics`) replaying its own actuator targets [T, B, nu]
    from the same start state [B]: the same engine, model, per-env fields, substeps and
    trajectory (so the solver works as hard), with no action mapping, reward, observation,
    bookkeeping or reset; and its arguments."""

    @jax.jit
    def run(fields, data, ctrls):
        def control_step(d, ctrl):
            return jax.vmap(env.physics)(fields, d.replace(ctrl=ctrl)), None

        return jax.lax.scan(control_step, data, ctrls)[0]

    return run, (state.info.fields, state.data, ctrls)


def prepare(env, batch: int, steps: int) -> list[tuple]:
    """The env program and its physics replay, each compiled, as (executable, args) pairs; the
    env program runs once for the control tape the replay follows."""
    run, args = env_program(env, batch, steps)
    env_exe = run.lower(*args).compile()
    _, ctrls = jax.block_until_ready(env_exe(*args))
    replay, replay_args = physics_program(env, args[0], ctrls)
    return [(env_exe, args), (replay.lower(*replay_args).compile(), replay_args)]


def prepare_then_time(items: list, prepare_one, time_one, threads: int) -> list:
    """prepare_one(item) for every item, `threads` at a time, then time_one(prepared) for each
    in turn: compiles overlap (XLA compiles outside the GIL), and nothing runs beside a timing."""
    with ThreadPoolExecutor(max(1, threads)) as pool:
        prepared = list(pool.map(prepare_one, items))
    return [time_one(p) for p in prepared]


def env_rate(env, batch: int, steps: int, repeats: int) -> tuple[float, jax.Array, object]:
    """Control-steps/s of env_program; also the actuator targets it applied [T, B, nu] and the
    start state, for the physics replay."""
    run, args = env_program(env, batch, steps)
    seconds, (_, ctrls) = seconds_per_call(run, *args, repeats=repeats)
    return batch * steps / seconds, ctrls, args[0]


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
    parser.add_argument("--threads", type=int, default=1,
                        help="programs compiled side by side before any is timed")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="env settings, e.g. sim_dt=0.0125 ls_iterations=4")
    args = parser.parse_args()
    use_compilation_cache()
    device = jax.devices()[0].device_kind
    overrides = {k: type_value(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    rows, items = [], []
    cams = {"off": [False], "on": [True], "both": [False, True]}[args.camera]
    for name, camera in ((n, c) for n in args.tasks for c in cams):
        if camera and name in tasks.STAGED_TASKS:
            continue  # no camera on staged tasks yet
        env = tasks.make(name, camera=camera, **overrides)
        items += [(name, camera, env, batch) for batch in args.batch]

    def rate(program, batch: int) -> float:
        exe, program_args = program
        return batch * args.steps / seconds_per_call(exe, *program_args, repeats=args.repeats)[0]

    def time_one(item_and_programs) -> None:
        (name, camera, env, batch), (env_program, replay) = item_and_programs
        full, bare = rate(env_program, batch), rate(replay, batch)
        report.emit(rows, {"device": device, "mujoco": mujoco.__version__, "task": name,
                           "camera": camera, "batch": batch,
                           **overrides, "substeps": env.config.substeps,
                           "env_steps_per_s": round(full), "physics_steps_per_s": round(bare),
                           "ratio": round(full / bare, 3)})

    prepare_then_time(items, lambda it: (it, prepare(it[2], it[3], args.steps)), time_one,
                      args.threads)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
