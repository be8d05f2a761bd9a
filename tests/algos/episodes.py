"""One recorded episode of the scripted expert per task, shared by the demos, rollout and MCAP
tests: one compiled program serves all three (each of their own compiled ~45 s on 2 cores)."""

import functools

import jax
import jax.numpy as jnp

from sage_jax import tasks
from sage_jax.algos import demos, record, rollout
from sage_jax.io import mcap
from sage_jax.observation import PK_FRACTION

EXPERT_NOISE = 0.1  # the SFT warm-up's default action noise


def exact_tracker(params, state):
    """A guide whose tracked P_k^t is read from the observation (the simulator's, exactly)."""
    info = state.info
    lo, hi = info.p_s.joint_range[:, 0], info.p_s.joint_range[:, 1]
    q = lo + state.obs["privileged"][:, PK_FRACTION] * (hi - lo)
    guide = info.guide.replace(q=q, tracked=jnp.ones_like(info.guide.tracked))
    return state.replace(info=info.replace(guide=guide))


def noisy_expert(env):
    """The scripted expert with the warm-up's Gaussian action noise, as a policy."""
    expert = demos.ScriptedExpert(env)

    def act(state, key):
        label = jax.vmap(expert.act)(state)
        return label + EXPERT_NOISE * jax.random.normal(key, label.shape)
    return rollout.scripted(act)


@functools.cache
def expert_recording(name: str = "drawer", num_envs: int = 4) -> mcap.Recording:
    """The noisy expert's episode (less its last step: no autoreset) on `num_envs` instances of
    task `name` with the tracking guide exact on every state; steps [T, num_envs, ...]."""
    env = tasks.make(name, tracking=True)
    rec = record.recorder(env, noisy_expert(env), guide=exact_tracker)
    return rec(jax.random.split(jax.random.PRNGKey(22), num_envs))
