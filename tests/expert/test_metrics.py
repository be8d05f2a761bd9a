"""The reliability metrics: surface samples on every geom kind, and the two-sided distance that
sees what the camera does not."""

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.concepts import library
from sage_jax.concepts.assets import GeomPose
from sage_jax.expert import dataset, metrics

IDENTITY = jnp.array([1.0, 0.0, 0.0, 0.0])


def test_surface_samples_lie_on_their_geom_and_spread_by_area():
    @jax.jit
    def off_surface(key):
        out = {}
        for kind, size in {"box": [0.5, 0.5, 0.01], "capsule": [0.02, 0.1, 0.0],
                           "sphere": [0.03, 0.0, 0.0]}.items():
            geom = GeomPose(pos=jnp.zeros(3), quat=IDENTITY, size=jnp.array(size))
            points, _ = metrics._geom_samples(key, kind, geom, 4096)
            out[kind] = (jnp.max(metrics._surface_distance(kind, geom, points)), points)
        return out

    out = off_surface(jax.random.PRNGKey(0))
    for kind, (distance, _) in out.items():
        assert float(distance) < 1e-6, kind
    # A flat box: its two large faces hold 0.5² / (0.5² + 2·0.5·0.01) = 96 % of the area.
    box = np.asarray(out["box"][1])
    assert 0.94 < np.mean(np.abs(np.abs(box[:, 2]) - 0.01) < 1e-7) < 0.98
    # A capsule's cylinder holds 2·0.1 / (2·0.1 + 2·0.02) = 5/6 of its area.
    capsule = np.asarray(out["capsule"][1])
    assert 0.80 < np.mean(np.abs(capsule[:, 2]) < 0.1) < 0.87


def test_a_part_wrong_where_the_camera_cannot_see_costs_only_two_sided():
    """A drawer rebuilt 1.5× too deep: its front (all the camera sees) is where the true one
    is, so the distance from the observed points stays 0; the two-sided one does not."""
    blueprint = library.get(library.CATEGORIES["drawer"].concept)
    data = dataset.generate("drawer", 1, seed=5, cfg=dataset.DatasetConfig(
        num_points=64, resolution=16, noise_std=0.0))
    truth = blueprint.unflatten(jnp.asarray(data["params"][0]))
    q, points = jnp.asarray(data["p_k0"][0]), jnp.asarray(data["points"][0])
    deeper = jax.tree.map(lambda x: x, truth)
    deeper["carcass"]["depth"] = 1.5 * truth["carcass"]["depth"]

    @jax.jit
    def distances(estimate):
        seen = jnp.mean(metrics.part_surface_distance(blueprint, estimate, q, points))
        return seen, *metrics.two_sided_distance(jax.random.PRNGKey(0), blueprint, estimate,
                                                 q, truth, q)

    exact, deep = distances(truth), distances(deeper)
    np.testing.assert_allclose(exact, 0.0, atol=1e-6)
    assert float(deep[0]) < 1e-6
    assert float(deep[1]) > 0.004 and float(deep[2]) > 0.03  # metres, each direction
