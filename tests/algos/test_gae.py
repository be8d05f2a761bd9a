"""GAE against a plain Python loop."""

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.algos.gae import gae


def _loop_gae(r, v, d, tr, last, gamma, lam):
    t_len, b = r.shape
    adv = np.zeros_like(r)
    for j in range(b):
        running = 0.0
        for t in reversed(range(t_len)):
            nxt = last[j] if t == t_len - 1 else v[t + 1, j]
            if tr[t, j]:
                nxt = v[t, j]
            elif d[t, j]:
                nxt = 0.0
            delta = r[t, j] + gamma * nxt - v[t, j]
            running = delta + (0.0 if d[t, j] else gamma * lam * running)
            adv[t, j] = running
    return adv, adv + v


def test_gae_matches_python_loop():
    rng = np.random.default_rng(0)
    t_len, b = 12, 5
    r = rng.normal(size=(t_len, b)).astype(np.float32)
    v = rng.normal(size=(t_len, b)).astype(np.float32)
    d = rng.random((t_len, b)) < 0.2
    tr = d & (rng.random((t_len, b)) < 0.5)
    last = rng.normal(size=b).astype(np.float32)
    adv, ret = jax.jit(gae, static_argnums=(5, 6))(jnp.asarray(r), jnp.asarray(v),
                                                  jnp.asarray(d), jnp.asarray(tr),
                                                  jnp.asarray(last), 0.97, 0.9)
    ref_adv, ref_ret = _loop_gae(r, v, d, tr, last, 0.97, 0.9)
    np.testing.assert_allclose(adv, ref_adv, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, atol=1e-5)


def test_gae_one_step_hand_value():
    # r = 1, V(s0) = 0.5, V(s1) = 2, γ = 0.9: δ = 1 + 0.9·2 − 0.5 = 2.3
    adv, _ = gae(jnp.ones((1, 1)), jnp.full((1, 1), 0.5), jnp.zeros((1, 1), bool),
                 jnp.zeros((1, 1), bool), jnp.full((1,), 2.0), 0.9, 0.95)
    np.testing.assert_allclose(adv, [[2.3]], atol=1e-6)
