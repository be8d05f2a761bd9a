"""Imitation benchmark: how closely each student fits the scripted expert's actions offline.
Demonstrations of fresh episodes (β = 1: the expert acts, with its SFT noise), then `--steps`
Adam steps of the SFT loss on them; the action MSE on those demonstrations and on demonstrations
of other episodes, every `--every` steps; then the student's own success, acting alone (its mean
action, and a sample of its Gaussian as RL acts) for one episode on fresh objects. A student
whose held-out error stays high cannot see what the expert acts on. A low offline error is not
enough: on the expert's own states the TCP's place along the expert's path gives the object
away, so `vla_blank` (the camera student with every image blanked, in its demonstrations and
its episodes) is the control that shows whether the image is used; only closed-loop success
tells the two apart.

    python -m experiments.vla_imitation --task drawer --envs 64 --episodes 4 --steps 2000 \
        --students state vla vla_camera vla_blank --json experiments/results/vla_imitation_cpu.json

`vla_wrist` adds the hand's wrist camera (its own patch tokens) to the front camera.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import optax

from benchmarks import report
from sage_jax.algos import config, demos, sft
from sage_jax.algos.rollout import scripted
from sage_jax.algos.trainer import Trainer
from sage_jax.cache import use_compilation_cache
from sage_jax.policy import state_policy

STUDENTS = {"state": ["policy.kind=state"], "vla": ["policy.kind=vla"],
            "vla_camera": ["policy.kind=vla", "env.camera=true"],
            "vla_wrist": ["policy.kind=vla", "env.camera=true", "env.wrist_camera=true"],
            "vla_blank": ["policy.kind=vla", "env.camera=true"]}
BLANK = {"vla_blank"}  # students whose images are blanked


def blanked(obs: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """The observation with empty images: depth 0 (no hit) and background labels."""
    images = ("depth", "seg", "wrist_depth", "wrist_seg")
    return {**obs, **{k: jnp.zeros_like(obs[k]) for k in images if k in obs}}


def demonstrations(trainer: Trainer, params: dict, key: jax.Array, episodes: int,
                   blank: bool = False) -> sft.Demo:
    """`episodes` episodes of every env with the expert acting, flattened to [N, ...] (the
    images blanked where `blank`)."""
    cfg = trainer.cfg

    @jax.jit
    def episode(k):
        k_reset, k_roll = jax.random.split(k)
        state = jax.vmap(trainer.env.reset)(jax.random.split(k_reset, cfg.num_envs))
        _, demo = sft.collect(trainer.env, trainer.expert, trainer.apply, params, state, k_roll,
                              trainer.env.config.episode_steps, jnp.float32(1.0),
                              cfg.sft.expert_noise, trainer.warmup_gamma)
        demo = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), demo)
        return demo.replace(obs=blanked(demo.obs)) if blank else demo

    parts = [episode(k) for k in jax.random.split(key, episodes)]
    return jax.tree.map(lambda *x: jnp.concatenate(x), *parts)


def fit(trainer: Trainer, params: dict, train: sft.Demo, held_out: sft.Demo, steps: int,
        batch: int, every: int, key: jax.Array) -> tuple[dict, list[dict]]:
    """Adam (the SFT learning rate) on minibatches of `train`; the fitted params, and the action
    MSE on as many of its rows as `held_out` has and on `held_out`, every `every` steps."""
    optimizer = optax.adam(trainer.cfg.sft.learning_rate)
    opt_state = optimizer.init(params)
    rows_in_train = train.label.shape[0]

    @jax.jit
    def step(p, s, k):
        idx = jax.random.randint(k, (batch,), 0, rows_in_train)
        minibatch = jax.tree.map(lambda x: x[idx], train)
        grads, _ = jax.grad(sft.sft_loss, has_aux=True)(p, trainer.apply, minibatch)
        updates, s = optimizer.update(grads, s, p)
        return optax.apply_updates(p, updates), s

    @jax.jit
    def action_mse(p, demo):
        dist, _ = trainer.apply(p, demo.obs)
        return jnp.mean((dist.mean - demo.label) ** 2)

    probe = jax.tree.map(lambda x: x[:held_out.label.shape[0]], train)
    rows = []
    for i in range(steps + 1):
        if i % every == 0:
            rows.append({"step": i, "train_mse": float(action_mse(params, probe)),
                         "held_out_mse": float(action_mse(params, held_out))})
        if i < steps:
            params, opt_state = step(params, opt_state, jax.random.fold_in(key, i))
    return params, rows


def closed_loop_success(trainer: Trainer, params: dict, key: jax.Array, blank: bool = False,
                        sample: bool = False) -> float:
    """Fraction of one fresh episode per env that the student solves alone, acting its mean
    action or, with `sample`, a sample of its Gaussian (the image blanked where `blank`); []."""
    see = blanked if blank else (lambda obs: obs)

    def policy(state, k):
        dist = trainer.apply(params, see(state.obs))[0]
        return dist.sample(k) if sample else dist.mean

    rollout = demos.episode_rollout(trainer.env, scripted(policy))
    _, metrics = rollout(jax.random.split(key, trainer.cfg.num_envs))
    return float(jnp.mean(metrics["episode_success"][-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drawer")
    parser.add_argument("--students", nargs="+", default=list(STUDENTS), choices=list(STUDENTS))
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=4, help="training episodes per env")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--every", type=int, default=250)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", nargs="*", default=[], help="more train.py overrides")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    results = []
    for student in args.students:
        resolved = config.resolved([f"task={args.task}", f"seed={args.seed}",
                                    f"num_envs={args.envs}", *STUDENTS[student], *args.set])
        use_compilation_cache(resolved["cache_dir"])
        start = time.perf_counter()
        trainer = Trainer(config.from_mapping(resolved))
        keys = jax.random.split(jax.random.PRNGKey(args.seed), 5)
        blank = student in BLANK
        params = trainer.init(keys[0]).params
        train = demonstrations(trainer, params, keys[1], args.episodes, blank)
        held_out = demonstrations(trainer, params, keys[2], 1, blank)
        params = state_policy.update_obs_norm(params, train.obs)
        params, curve = fit(trainer, params, train, held_out, args.steps, args.batch, args.every,
                            keys[3])
        success = {mode: closed_loop_success(trainer, params, keys[4], blank, mode == "sampled")
                   for mode in ("mean", "sampled")}
        row = {"student": student, "task": args.task, "overrides": STUDENTS[student] + args.set,
               "demonstrations": int(train.label.shape[0]), "curve": curve,
               "final_train_mse": curve[-1]["train_mse"],
               "final_held_out_mse": curve[-1]["held_out_mse"],
               "closed_loop_success": success["mean"],
               "closed_loop_success_sampled": success["sampled"],
               "seconds": time.perf_counter() - start, "device": jax.devices()[0].device_kind}
        results.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "curve"}), flush=True)
    report.save(results, args.json)


if __name__ == "__main__":
    main()
