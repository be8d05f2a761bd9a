"""The rollout engine: with a guide, the guide and the reward are of the same post-step state."""

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.algos import demos
from sage_jax.observation import PK_FRACTION


def exact_tracker(params, state):
    """A guide whose tracked P_k^t is read from the observation (the simulator's, exactly)."""
    info = state.info
    lo, hi = info.p_s.joint_range[:, 0], info.p_s.joint_range[:, 1]
    q = lo + state.obs["privileged"][:, PK_FRACTION] * (hi - lo)
    guide = info.guide.replace(q=q, tracked=jnp.ones_like(info.guide.tracked))
    return state.replace(info=info.replace(guide=guide))


def test_the_reward_reads_the_guide_of_its_own_state(env_fns):
    """The expert pulls the drawer, so P_k^t changes every step: a tracker exact on each
    observation has zero error only where the reward reads the guide of the same state."""
    env, _, _ = env_fns("drawer", tracking=True)
    rollout = demos.episode_rollout(env, demos.expert_policy(demos.ScriptedExpert(env)),
                                    guide=exact_tracker)
    _, metrics = rollout(jax.random.split(jax.random.PRNGKey(4), 4))
    assert float(np.mean(metrics["episode_success"][-1])) > 0.5  # the part moved
    np.testing.assert_allclose(metrics["tracking_error"], 0.0, atol=1e-5)
