"""Evaluate a policy: `python eval.py run=runs/<id> episodes=256` (a trained run's last
checkpoint, or `checkpoint=<path>`; its own task and config), or
`python eval.py task=drawer policy=expert|random`; a sweep's member: `run=<sweep dir> member=N`.

A trained policy acts with its mean action, on fresh random instances. Prints success with a
95 % Wilson interval (for a task with several target parts also per part, by its instruction),
mean return, the mean of every reward term and (a run with a concept expert) the P_k^t
tracking error, and writes them as JSON (`out=...`); `mcap=<path>` also logs `mcap_envs` of
the rollouts to an MCAP file for Foxglove, and `video=<path>.gif` renders them (needs
MUJOCO_GL=egl or osmesa)."""

import json
import math
import sys

import jax
import numpy as np

from sage_jax import demo, tasks
from sage_jax.algos import demos, loop, record
from sage_jax.cache import use_compilation_cache
from sage_jax.io import mcap, video
from sage_jax.io.checkpoint import CheckpointError

POLICIES = loop.REFERENCE_POLICIES
DEFAULTS = {"task": "drawer", "policy": "expert", "run": "", "checkpoint": "", "member": "",
            "episodes": "64", "seed": "0", "out": "", "mcap": "", "mcap_envs": "2", "video": ""}


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def parse(argv: list[str]) -> dict[str, str]:
    """key=value arguments over DEFAULTS; an unknown key or value stops with its name."""
    args = dict(DEFAULTS)
    for item in argv:
        key, sep, value = item.partition("=")
        if not sep or key not in DEFAULTS:
            raise SystemExit(f"eval.py: bad argument '{item}'; allowed keys: {sorted(DEFAULTS)}")
        args[key] = value
    if args["member"] and not args["member"].isdigit():
        raise SystemExit(f"eval.py: member must be a member's index, got '{args['member']}'")
    if args["policy"] not in POLICIES:
        raise SystemExit(f"eval.py: unknown policy '{args['policy']}'; allowed: {POLICIES}")
    if args["task"] not in tasks.names():
        raise SystemExit(f"eval.py: unknown task '{args['task']}'; allowed: {tasks.names()}")
    return args


def policy_under_test(args: dict[str, str]):
    """(env, policy(params, state, key), params, name, guide(params, state) or None) for the
    arguments: a trained run's mean action (guided by its concept expert, if it has one), or
    a reference policy on a task (`loop.acting_policy`)."""
    try:
        return loop.acting_policy(args["task"], args["policy"], args["run"] or None,
                                  args["checkpoint"] or None,
                                  int(args["member"]) if args["member"] else None)
    except (loop.ConfigError, CheckpointError) as e:
        raise SystemExit(f"eval.py: {e}") from None


def main(argv: list[str]) -> dict:
    args = parse(argv)
    use_compilation_cache()
    env, policy, params, name, guide = policy_under_test(args)
    keys = jax.random.split(jax.random.PRNGKey(int(args["seed"])), int(args["episodes"]))
    _, metrics = demos.episode_rollout(env, policy, guide=guide)(keys, params)
    n = int(args["episodes"])
    wins = int(np.sum(np.asarray(metrics["episode_success"][-1])))
    lo, hi = wilson_interval(wins, n)
    summary = {"task": env.task.name, "policy": name, "episodes": n,
               "success": wins / n, "success_ci95": [lo, hi], **demo.summarise(metrics),
               "terms": {k: float(np.mean(v)) for k, v in metrics.items()}}
    print(f"{env.task.name} / {name}: success {wins}/{n} = {wins / n:.1%} "
          f"(95 % CI {lo:.1%}–{hi:.1%}), return {summary['return']:.2f}")
    parts = demos.success_by_instruction(env, keys, np.asarray(metrics["episode_success"][-1]))
    if parts:  # one instruction per target part: success on each
        summary["by_instruction"] = {
            text: {"success": part_wins / max(part_n, 1), "episodes": part_n,
                   "success_ci95": list(wilson_interval(part_wins, part_n))}
            for text, (part_wins, part_n) in parts.items()}
        for text, part in summary["by_instruction"].items():
            lo_i, hi_i = part["success_ci95"]
            print(f"  '{text}': {part['success']:.1%} of {part['episodes']} "
                  f"(95 % CI {lo_i:.1%}–{hi_i:.1%})")
    if "tracking_error" in summary["terms"]:  # a run with a concept expert
        summary["tracking_error"] = summary["terms"]["tracking_error"]
        print(f"  P_k^t tracking error: {summary['tracking_error']:.1%} of the joint range")
    for k, v in summary["terms"].items():
        print(f"  mean {k:<16} {v:.4f}")
    if args["out"]:
        with open(args["out"], "w") as f:
            json.dump(summary, f, indent=1)
    if args["mcap"] or args["video"]:
        logged = keys[:int(args["mcap_envs"])]
        recording = record.recorder(env, policy, guide=guide)(logged, params)
        if args["mcap"]:
            print(f"rollout log: {mcap.write(args['mcap'], recording)}")
        if args["video"]:
            try:
                print(f"video: {record.write_video(env, logged, recording, args['video'])}")
            except video.VideoError as e:
                raise SystemExit(f"eval.py: {e}") from None
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
