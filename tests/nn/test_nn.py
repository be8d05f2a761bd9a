"""nn modules against NumPy references and their defining properties."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.nn import attention as A
from sage_jax.nn import distributions as D
from sage_jax.nn import layers as L

KEY = jax.random.PRNGKey(0)


def test_linear_and_mlp_shapes_and_values():
    p = L.linear_init(KEY, 3, 2)
    x = jnp.ones((5, 3))
    np.testing.assert_allclose(L.linear(p, x), np.ones((5, 3)) @ np.asarray(p["w"]), atol=1e-6)
    m = L.mlp_init(KEY, (3, 8, 8, 4))
    assert L.mlp(m, jnp.ones((7, 3))).shape == (7, 4)
    assert sorted(m) == ["layer0", "layer1", "layer2"]


def test_layer_norm_normalises_the_last_axis():
    x = jax.random.normal(KEY, (4, 16)) * 3 + 2
    y = L.layer_norm(L.layer_norm_init(16), x)
    np.testing.assert_allclose(y.mean(-1), 0, atol=1e-5)
    np.testing.assert_allclose(y.std(-1), 1, atol=1e-3)


def test_batch_norm_train_and_eval_statistics():
    params, stats = L.batch_norm_init(3)
    x = jax.random.normal(KEY, (64, 3)) * 2 + 5
    y, new = L.batch_norm(params, stats, x, train=True, momentum=0.5)
    np.testing.assert_allclose(y.mean(0), 0, atol=1e-5)
    # running mean = 0.5·0 + 0.5·batch mean
    np.testing.assert_allclose(new["mean"], 0.5 * np.asarray(x).mean(0), atol=1e-5)
    y_eval, same = L.batch_norm(params, new, x, train=False)
    assert same is new
    expected = (np.asarray(x) - new["mean"]) / np.sqrt(np.asarray(new["var"]) + 1e-5)
    np.testing.assert_allclose(y_eval, expected, atol=1e-4)


def _reference_attention(p, x, ctx, heads):
    """Plain NumPy multi-head attention."""
    x, ctx = np.asarray(x, np.float64), np.asarray(ctx, np.float64)
    lin = lambda q, t: t @ np.asarray(q["w"]) + np.asarray(q["b"])
    q, k, v = lin(p["q"], x), lin(p["k"], ctx), lin(p["v"], ctx)
    d = x.shape[1] // heads
    outs = []
    for h in range(heads):
        s = slice(h * d, (h + 1) * d)
        logits = q[:, s] @ k[:, s].T / np.sqrt(d)
        w = np.exp(logits - logits.max(1, keepdims=True))
        w /= w.sum(1, keepdims=True)
        outs.append(w @ v[:, s])
    return lin(p["o"], np.concatenate(outs, 1))


def test_attention_matches_numpy_self_and_cross():
    x = jax.random.normal(KEY, (5, 8))
    ctx = jax.random.normal(jax.random.PRNGKey(1), (7, 6))
    p = A.attention_init(KEY, 8)
    np.testing.assert_allclose(A.attention(p, x, x, 2), _reference_attention(p, x, x, 2),
                               atol=1e-4)
    pc = A.attention_init(KEY, 8, kv_dim=6)
    np.testing.assert_allclose(A.attention(pc, x, ctx, 4), _reference_attention(pc, x, ctx, 4),
                               atol=1e-4)


def test_attention_mask_blocks_keys():
    x = jax.random.normal(KEY, (3, 4))
    p = A.attention_init(KEY, 4)
    mask = jnp.array([[True, False, False]] * 3)
    ctx = x.at[1:].set(100.0)  # masked keys' values must not leak
    out = A.attention(p, x, ctx, 1, mask)
    ref = A.attention(p, x, x[:1], 1)
    np.testing.assert_allclose(out, ref, atol=1e-4)


def test_attention_rejects_bad_heads():
    with pytest.raises(ValueError, match="num_heads=3"):
        A.attention(A.attention_init(KEY, 8), jnp.ones((2, 8)), jnp.ones((2, 8)), 3)


def test_transformer_block_self_and_cross_under_vmap():
    p = A.transformer_block_init(KEY, 16)
    x = jax.random.normal(KEY, (4, 6, 16))
    assert jax.jit(jax.vmap(lambda t: A.transformer_block(p, t, 4)))(x).shape == (4, 6, 16)
    pc = A.transformer_block_init(KEY, 16, context_dim=12)
    ctx = jnp.ones((4, 9, 12))
    out = jax.vmap(lambda t, c: A.transformer_block(pc, t, 4, context=c))(x, ctx)
    assert out.shape == (4, 6, 16) and bool(jnp.all(jnp.isfinite(out)))


def test_diag_normal_against_closed_forms():
    dist = D.DiagNormal(mean=jnp.array([0.5, -1.0]), log_std=jnp.log(jnp.array([0.2, 2.0])))
    x = jnp.array([0.7, 1.0])
    # log N(0.7; 0.5, 0.2) + log N(1; -1, 2): each -0.5 z² - log σ - 0.5 log 2π
    expected = sum(-0.5 * z * z - np.log(s) - 0.5 * np.log(2 * np.pi)
                   for z, s in ((1.0, 0.2), (1.0, 2.0)))
    assert float(dist.log_prob(x)) == pytest.approx(expected, abs=1e-5)
    expected_h = sum(np.log(s) + 0.5 * (1 + np.log(2 * np.pi)) for s in (0.2, 2.0))
    assert float(dist.entropy()) == pytest.approx(expected_h, abs=1e-5)
    np.testing.assert_allclose(dist.mode(), dist.mean)
    samples = jax.vmap(dist.sample)(jax.random.split(KEY, 20000))
    np.testing.assert_allclose(samples.mean(0), dist.mean, atol=0.05)
    np.testing.assert_allclose(samples.std(0), [0.2, 2.0], atol=0.05)
    assert float(dist.kl(dist)) == pytest.approx(0.0, abs=1e-6)
    other = D.DiagNormal(mean=jnp.zeros(2), log_std=jnp.zeros(2))
    assert float(dist.kl(other)) > 0


def test_diag_normal_std_floor_raises_only_the_stds_below_it():
    dist = D.DiagNormal(mean=jnp.array([0.5, -1.0]), log_std=jnp.log(jnp.array([0.02, 2.0])))
    floored = dist.with_min_std(0.1)
    np.testing.assert_allclose(jnp.exp(floored.log_std), [0.1, 2.0], rtol=1e-6)
    np.testing.assert_array_equal(floored.mean, dist.mean)
    assert dist.with_min_std(0.0) is dist


def test_running_stats_match_numpy_over_batches():
    from sage_jax.nn import normalize

    x = np.random.default_rng(0).normal(3.0, 2.0, (300, 5)).astype(np.float32)
    stats = normalize.running_stats_init(5)
    for chunk in np.split(x, [7, 100, 180]):
        stats = normalize.running_stats_update(stats, jnp.asarray(chunk))
    np.testing.assert_allclose(stats["mean"], x.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats["var"], x.var(0), rtol=1e-4)
    assert float(stats["count"]) == 300
    z = normalize.normalize(stats, jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(z).mean(0), 0.0, atol=1e-4)
    np.testing.assert_allclose(np.asarray(z).std(0), 1.0, rtol=1e-3)


def test_normalizer_statistics_get_no_gradient():
    from sage_jax.nn import normalize

    stats = normalize.running_stats_update(normalize.running_stats_init(2),
                                           jnp.array([[0.0, 1.0], [2.0, 5.0]]))
    grad = jax.grad(lambda s: jnp.sum(normalize.normalize(s, jnp.ones(2))))(stats)
    assert all(float(jnp.abs(g).max()) == 0.0 for g in jax.tree.leaves(grad))
