"""Fitting an instance to its points: from a perturbed true instance, the fit brings the
rebuilt part back onto the points and its P_s back towards the truth, inside the ranges."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.concepts import library
from sage_jax.expert import dataset, fit, metrics
from sage_jax.expert import structural as st

MODEL = st.StructuralConfig()  # the fit reads the concept vocabulary and bounds, no weights
SMALL = dataset.DatasetConfig(num_points=64, resolution=16, noise_std=0.0)
FIT = fit.FitConfig(steps=100)


@functools.cache
def _batch(category: str) -> dict[str, jax.Array]:
    d = dataset.generate(category, 4, seed=5, cfg=SMALL)
    return {k: jnp.asarray(v[d["visible"] > 0]) for k, v in d.items()}


@pytest.mark.parametrize("category", ["drawer", pytest.param("door", marks=pytest.mark.heavy)])
def test_fit_brings_a_perturbed_instance_back_onto_its_points(category):
    batch = _batch(category)
    concept = MODEL.concept_index(library.CATEGORIES[category].concept)
    _, _, valid = st.param_bounds(MODEL.concepts)
    real = np.concatenate([valid[concept], [True]])
    blueprint = library.get(MODEL.concepts[concept])
    names = [n for group in blueprint.param_ranges.values() for n in group]
    # The hinge's side is a sign (no gradient): the head's is right (RESULTS), so it stays.
    moved = real & ~np.isin(np.arange(real.size), [names.index(n) for n in names
                                                   if n == "hinge_side"])
    truth = st.targets(MODEL, batch)
    # As far off as the head's estimates are (the fit's start): 8 % of each range, random signs.
    signs = jnp.sign(jax.random.normal(jax.random.PRNGKey(0), truth.shape))
    start = jnp.where(moved, jnp.clip(truth + 0.08 * signs, 0.0, 1.0), truth)
    distance = jax.jit(jax.vmap(functools.partial(fit.concept_distance, MODEL, concept)))
    fitted = jax.jit(jax.vmap(lambda e, x: fit.fit_concept(MODEL, concept, e, x, FIT)))(
        start, batch["points"])
    before, after = distance(start, batch["points"]), distance(fitted, batch["points"])
    assert float(jnp.min(before)) > 0.004  # metres: the perturbed part is visibly off
    assert float(jnp.mean(after)) < 0.3 * float(jnp.mean(before))
    assert float(jnp.max(after)) < 0.003
    # The parameters stay in their ranges, the padding where it was; and P_s nears the truth.
    assert bool(jnp.all((fitted >= 0) & (fitted <= 1)))
    np.testing.assert_array_equal(np.asarray(fitted)[:, ~real], np.asarray(start)[:, ~real])

    @jax.jit
    def part_position_error(estimates):
        p_s = jax.vmap(lambda e: blueprint.structural_params(blueprint.unflatten(
            st.decode(MODEL, jnp.int32(concept), e))))(estimates)
        return jnp.mean(jnp.linalg.norm(p_s.part_pos - batch["part_pos"], axis=-1))

    assert float(part_position_error(fitted)) < 0.6 * float(part_position_error(start))


def test_class_fit_moves_the_generic_part_onto_its_points():
    batch = _batch("door")
    centroid = jnp.mean(batch["points"], axis=1)
    start = st.generic_targets(batch).at[:, 0:3].add(0.3)  # the joint origin 3 cm off per axis
    distance = jax.jit(jax.vmap(fit.class_distance))
    fitted = jax.jit(jax.vmap(functools.partial(fit.fit_class, fit=FIT)))(
        start, batch["concept_class"], centroid, batch["points"])
    before = distance(start, batch["concept_class"], centroid, batch["points"])
    after = distance(fitted, batch["concept_class"], centroid, batch["points"])
    assert bool(jnp.all(jnp.isfinite(after)))
    assert float(jnp.mean(after)) < 0.3 * float(jnp.mean(before))
    # The joint's axis, range and P_k^0, which the points do not pin, stay as they started.
    kept = ~fit.CLASS_FITTED
    np.testing.assert_array_equal(np.asarray(fitted)[:, kept], np.asarray(start)[:, kept])


def test_the_surface_distance_s_min_sends_its_gradient_to_one_entry():
    """A tie gets one entry's gradient (jnp.min's rule compares x with the result, which
    compiled at LLVM -O0 matched no entry and made the class fit's gradient 0/0)."""
    x = jnp.array([[1.0, 2.0], [1.0, 3.0], [4.0, 0.5]])
    grad = jax.jit(jax.grad(lambda v: metrics._min(v, axis=0).sum()))(x)
    np.testing.assert_array_equal(grad, [[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(metrics._max(x, axis=-1), [2.0, 3.0, 4.0])
