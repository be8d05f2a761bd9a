"""L_kcs, L_align, λ_a(t) and the total-loss combiner."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.guidance import losses as L


def test_kcs_aligned_opposite_orthogonal():
    v = jnp.array([0.0, 0.6, 0.8])
    assert float(L.kcs_loss(2.5 * v, v)) == pytest.approx(0.0, abs=1e-6)
    assert float(L.kcs_loss(-v, v)) == pytest.approx(2.0, abs=1e-6)
    assert float(L.kcs_loss(jnp.array([1.0, 0, 0]), v)) == pytest.approx(1.0, abs=1e-6)


def test_kcs_finite_value_and_gradient_at_zero_action():
    v = jnp.array([1.0, 0.0, 0.0])
    value, grad = jax.value_and_grad(L.kcs_loss)(jnp.zeros(3), v)
    assert float(value) == 1.0
    assert bool(jnp.all(jnp.isfinite(grad)))
    tiny = jax.grad(L.kcs_loss)(jnp.full(3, 1e-6), v)
    assert bool(jnp.all(jnp.isfinite(tiny)))


def test_kcs_gradient_turns_the_action_toward_v_star():
    v = jnp.array([0.0, 1.0, 0.0])
    a = jnp.array([1.0, 0.2, 0.0])
    g = jax.grad(L.kcs_loss)(a, v)
    assert float(L.kcs_loss(a - 0.1 * g, v)) < float(L.kcs_loss(a, v))


def test_align_loss_hand_values():
    a = jnp.array([[1.0, 0.0], [0.0, 2.0]])
    t = jnp.array([[3.0, 0.0], [1.0, 0.0]])
    # token 0: 1 − 1 = 0; token 1: 1 − 0 = 1; mean 0.5
    assert float(L.align_loss(a, t)) == pytest.approx(0.5)


def test_align_weight_schedule():
    # λ_a0 = 0.5, T_a = 100: t = 0 -> 0.5, t = 50 -> 0.25, t >= 100 -> 0
    w = [float(L.align_weight(t, 0.5, 100)) for t in (0, 50, 100, 150)]
    np.testing.assert_allclose(w, [0.5, 0.25, 0.0, 0.0])


def test_total_loss_combines_with_weights():
    # 1 + 0.5·0.4 + 0.25·2 = 1.7
    loss, metrics = L.total_loss(jnp.float32(1.0), jnp.float32(0.4), jnp.float32(2.0), 0.5, 0.25)
    assert float(loss) == pytest.approx(1.7)
    assert set(metrics) >= {"loss_task", "loss_kcs", "loss_align", "lambda_align"}


def test_losses_vmap_over_batch():
    a = jax.random.normal(jax.random.PRNGKey(0), (7, 3))
    v = jax.random.normal(jax.random.PRNGKey(1), (7, 3))
    out = jax.jit(jax.vmap(L.kcs_loss))(a, v)
    assert out.shape == (7,) and bool(jnp.all((out >= 0) & (out <= 2)))
