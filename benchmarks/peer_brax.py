"""brax's PPO and the project's PPO side by side on the same env: steady training control-steps/s
of each, their ratio, and wall-clock from launch (compile included) to 90 % success.

    python -m benchmarks.peer_brax --task drawer --batch 4096 16384 --steps 20000000
    python -m benchmarks.peer_brax --task drawer --batch 64 --steps 200000   # the CPU

Both train the env `train.py` builds for `task` and `--set`, on MJX's JAX engine (the same
reward, the project's autoreset: brax gets it as `interop.brax.BatchedTaskEnv` with
`wrap_env=False`) with the same hyper-parameters: B envs, unroll 20 (`algo.rollout_steps`),
4 epochs of 4 minibatches, γ 0.99, λ 0.95, clip 0.2, learning rate 3e-4, no entropy bonus,
gradient norm 0.5, normalised observations and advantages, hidden widths 128 × 128. What
still differs is each library's own: brax has separate policy and value networks and a
tanh-squashed Gaussian, ours a shared torso, a Gaussian clipped to the action box and an
annealed learning rate.

Success is the latched success of finished episodes under the stochastic policy: ours from the
training rollouts (every iteration that ended an episode; the final one is the last such),
brax's from its evaluator (`--evals` times, fresh episodes on `--eval-envs` envs); brax's time
to 90 % leaves out its evaluations' time (`eval/walltime`). Steady rate: ours over the
iterations after the first (the compile), brax's `training/sps` (its epochs without
evaluation), median over the evaluations after the first.
Needs the brax extra (`pip install -e ".[brax]"`).
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from benchmarks import report
from sage_jax.algos import config
from sage_jax.algos.trainer import Trainer
from sage_jax.cache import use_compilation_cache

SUCCESS = 0.9


def ours(trainer: Trainer, steps: int, launch: float) -> dict:
    """The project's PPO for `steps` env steps: steady control-steps/s, seconds from `launch`
    to 90 % success (None: not reached), final success."""
    step, runner = jax.jit(trainer.iteration), jax.jit(trainer.init)(jax.random.PRNGKey(0))
    per_iteration = trainer.steps_per_iteration
    times, successes = [], []
    for _ in range(max(2, -(-steps // per_iteration))):
        runner, metrics = step(runner)
        successes.append(float(metrics["success"]))  # waits for the iteration
        times.append(time.perf_counter())
    reached = next((t - launch for t, s in zip(times, successes, strict=True)
                    if s >= SUCCESS), None)
    rate = per_iteration * (len(times) - 1) / (times[-1] - times[0])
    ended = [s for s in successes if np.isfinite(s)]  # NaN: no episode ended that iteration
    return {"steps_per_s": rate, "to_90_s": reached, "final_success": ended[-1] if ended else None,
            "env_steps": per_iteration * len(times)}


def brax_ppo(trainer: Trainer, steps: int, evals: int, eval_envs: int, launch: float) -> dict:
    """brax's PPO on the same env and hyper-parameters (module docstring); as `ours`."""
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    from sage_jax.interop.brax import BatchedTaskEnv

    algo, batch = trainer.cfg.algo, trainer.cfg.num_envs
    seen = []
    factory = lambda obs, act, **kw: ppo_networks.make_ppo_networks(
        obs, act, policy_hidden_layer_sizes=(128, 128), value_hidden_layer_sizes=(128, 128),
        **kw)
    env = BatchedTaskEnv(trainer.env)
    ppo.train(env, wrap_env=False, num_timesteps=steps, episode_length=env.episode_length,
              num_envs=batch, batch_size=batch // algo.minibatches,
              num_minibatches=algo.minibatches, unroll_length=algo.rollout_steps,
              num_updates_per_batch=algo.epochs, learning_rate=algo.learning_rate,
              entropy_cost=algo.entropy_coef, discounting=algo.gamma,
              gae_lambda=algo.gae_lambda, clipping_epsilon=algo.clip_eps,
              max_grad_norm=algo.max_grad_norm, normalize_observations=True,
              num_evals=evals, num_eval_envs=eval_envs, network_factory=factory, seed=0,
              progress_fn=lambda n, m: seen.append((time.perf_counter(), n, m)))
    success = [float(m["eval/episode_final_success"]) for _, _, m in seen]
    reached = next((t - launch - float(m["eval/walltime"]) for (t, _, m), s in
                    zip(seen, success, strict=True) if s >= SUCCESS), None)
    rates = [float(m["training/sps"]) for _, _, m in seen[1:] if "training/sps" in m]
    return {"steps_per_s": float(np.median(rates)), "to_90_s": reached,
            "final_success": success[-1], "env_steps": int(seen[-1][1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drawer")
    parser.add_argument("--batch", nargs="+", type=int, default=[64])
    parser.add_argument("--steps", type=int, default=200_000, help="env steps per run")
    parser.add_argument("--evals", type=int, default=10, help="brax's evaluations")
    parser.add_argument("--eval-envs", type=int, default=256)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for batch in args.batch:
        # MJX's JAX engine for both: brax's evaluator shards the step over a device mesh that
        # the C engine's host callback cannot join (interop.brax).
        resolved = config.resolved([f"task={args.task}", "algo=ppo", "warmup=none",
                                    "env.impl=jax", f"num_envs={batch}",
                                    f"total_steps={args.steps}", *args.set])
        use_compilation_cache(resolved["cache_dir"])
        results = {}
        for name in ("sage_jax", "brax"):
            launch = time.perf_counter()
            trainer = Trainer(config.from_mapping(resolved))
            results[name] = (ours(trainer, args.steps, launch) if name == "sage_jax" else
                             brax_ppo(trainer, args.steps, args.evals, args.eval_envs, launch))
            print(f"B={batch} {name}: {results[name]}", flush=True)  # before the other's run
        row = {"task": args.task, "batch": batch, "overrides": args.set,
               **{f"{n}_{k}": (round(v, 3) if isinstance(v, float) else v)
                  for n, r in results.items() for k, v in r.items()},
               "ratio": round(results["sage_jax"]["steps_per_s"]
                              / results["brax"]["steps_per_s"], 3),
               "device": jax.devices()[0].device_kind}
        report.emit(rows, row)
    report.save(rows, args.json)


if __name__ == "__main__":
    main()
