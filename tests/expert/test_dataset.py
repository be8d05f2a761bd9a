"""Synthetic concept instances: labels, determinism per seed, the split's categories."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.concepts import library
from sage_jax.expert import dataset, metrics

SMALL = dataset.DatasetConfig(num_points=64, resolution=16, noise_std=0.0)


def test_instances_are_labelled_and_deterministic():
    a = dataset.generate("door", 3, seed=4, cfg=SMALL)
    b = dataset.generate("door", 3, seed=4, cfg=SMALL)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert a["points"].shape == (3, 64, 3) and (a["visible"] > 0).all()
    assert a["params"].shape == (3, dataset.MAX_PARAMS)
    assert (a["concept"] == dataset.CONCEPT_IDS.index("revolute_door")).all()
    lo, hi = a["joint_range"][:, 0], a["joint_range"][:, 1]
    assert ((a["p_k0"] >= lo) & (a["p_k0"] <= hi)).all() and a["revolute"].all()
    np.testing.assert_allclose(np.linalg.norm(a["axis_dir"], axis=1), 1.0, atol=1e-5)
    # A door seen at a different opening is a different cloud.
    other = dataset.generate("door", 3, seed=5, cfg=SMALL)
    assert not np.allclose(other["points"], a["points"])


@pytest.mark.parametrize("category", ["drawer", "bucket",
                                      pytest.param("storage_furniture", marks=pytest.mark.heavy)])
def test_noise_free_points_lie_on_the_part_rebuilt_from_the_true_parameters(category):
    """The reliability metric on the true parameters is ~0 (ray hits are on the surface)."""
    d = dataset.generate(category, 3, seed=0, cfg=SMALL)
    blueprint = library.get(library.CATEGORIES[category].concept)
    distance = jax.jit(jax.vmap(lambda v, q, x: metrics.part_surface_distance(
        blueprint, blueprint.unflatten(v), q, x)))(d["params"], d["p_k0"], d["points"])
    seen = d["visible"] > 0  # at 16×16 rays a thin bucket handle can fall between rays
    assert seen.any() and float(jnp.max(distance[seen])) < 1e-3  # metres
    # ... and a wrong joint state is visibly off.
    off = jax.vmap(lambda v, q, x: metrics.part_surface_distance(
        blueprint, blueprint.unflatten(v), q, x))(d["params"], d["p_k0"] + 0.1, d["points"])
    assert float(jnp.mean(off[seen])) > 5e-3


def test_each_instance_carries_its_target_part_s_instruction():
    from sage_jax import tasks
    from sage_jax.observation import tokenize

    d = dataset.generate("storage_furniture", 6, seed=0, cfg=SMALL)
    asked = {tuple(t) for t in d["instruction"]}
    allowed = {tuple(tokenize(t)) for t in tasks.TASKS["storage_furniture"].instructions}
    assert d["instruction"].shape == (6, 8) and asked <= allowed and len(asked) > 1
    door = dataset.generate("door", 2, seed=0, cfg=SMALL)["instruction"]
    np.testing.assert_array_equal(door, np.stack([tokenize("open the door")] * 2))


def test_split_stacks_its_categories_and_unknown_names_fail():
    with pytest.raises(KeyError, match="unknown category 'oven'"):
        dataset.generate("oven", 1, 0, SMALL)
    assert set(library.categories("test")) == {"bucket", "kitchen_pot"}
    held_out = dataset.generate_split("test", 1, seed=0, cfg=SMALL)
    assert sorted(held_out["category"].tolist()) == ["bucket", "kitchen_pot"]
