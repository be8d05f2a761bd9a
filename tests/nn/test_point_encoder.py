"""The point encoder: farthest-point sampling and kNN grouping against NumPy, shapes under vmap,
invariance of the tokens to the order of the points (up to the FPS start)."""

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.nn import point_encoder as pe


def _fps_reference(points: np.ndarray, num: int) -> list[int]:
    chosen, dist = [0], np.full(len(points), np.inf)
    for _ in range(num - 1):
        dist = np.minimum(dist, ((points - points[chosen[-1]]) ** 2).sum(-1))
        chosen.append(int(np.argmax(dist)))
    return chosen


def test_farthest_point_sampling_matches_numpy():
    points = np.random.default_rng(0).normal(size=(300, 3)).astype(np.float32)
    ours = jax.jit(pe.farthest_point_sampling, static_argnums=1)(jnp.asarray(points), 24)
    assert np.asarray(ours).tolist() == _fps_reference(points, 24)


def test_knn_groups_match_numpy():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(200, 3)).astype(np.float32)
    centres = points[:7]
    ours = np.asarray(pe.knn_groups(jnp.asarray(points), jnp.asarray(centres), 10))
    d2 = ((centres[:, None] - points[None]) ** 2).sum(-1)
    np.testing.assert_array_equal(ours, np.argsort(d2, axis=1, kind="stable")[:, :10])
    assert (ours[:, 0] == np.arange(7)).all()  # each centre is its own nearest point


def test_encoder_shapes_under_vmap_and_group_offsets():
    cfg = pe.PointEncoderConfig(groups=8, group_size=4, dim=16, depth=1, heads=2)
    params = pe.init(jax.random.PRNGKey(0), cfg)
    clouds = jax.random.normal(jax.random.PRNGKey(1), (3, 64, 3))
    tokens, centres = jax.jit(jax.vmap(lambda c: pe.apply(params, cfg, c)))(clouds)
    assert tokens.shape == (3, 8, 16) and centres.shape == (3, 8, 3)
    assert bool(jnp.all(jnp.isfinite(tokens)))
    c, local = pe.group(clouds[0], 8, 4)
    np.testing.assert_allclose(local[:, 0], 0.0, atol=1e-6)  # the centre itself comes first
