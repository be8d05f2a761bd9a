"""Shared concept classes: every category's target part falls in a class, the held-out
categories' classes occur among the training ones, and the generic part (two boxes on a joint)
explains the camera's points of the part."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.concepts import classes, library
from sage_jax.concepts import transforms as tf
from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import KinematicParams
from sage_jax.expert import dataset, metrics
from sage_jax.expert import structural as st

SMALL = dataset.DatasetConfig(num_points=64, resolution=16, noise_std=0.0)
EXPECTED = {"drawer": "slide", "door": "vertical_hinge", "microwave": "vertical_hinge",
            "laptop": "horizontal_hinge", "faucet": "vertical_hinge",
            "window": "slide", "kettle": "slide", "kitchen_pot": "slide",
            "bucket": "horizontal_hinge"}


@pytest.mark.parametrize("category", sorted(EXPECTED))
def test_each_categorys_part_has_its_class_and_a_yawed_frame(category):
    blueprint = library.get(library.CATEGORIES[category].concept)
    for seed in range(3):
        p = blueprint.sample(jax.random.PRNGKey(seed))
        ps = blueprint.structural_params(p)
        assert classes.CLASSES[int(classes.class_of(ps))] == EXPECTED[category]
        # The generic heading rebuilds the part frame (part frames are yawed only).
        heading = tf.yaw_quat(classes.generic_part(blueprint, p).yaw)
        np.testing.assert_allclose(np.abs(heading @ ps.part_quat), 1.0, atol=1e-5)


def test_held_out_classes_are_trained_classes():
    trained = {EXPECTED[c] for c in library.categories("train") if c in EXPECTED}
    assert {EXPECTED[c] for c in library.categories("test")} <= trained


def _joint_axis(category: str) -> tuple[float, ...]:
    """The target part's joint axis in the object frame (an unturned instance), rounded."""
    blueprint = library.get(library.CATEGORIES[category].concept)
    p = blueprint.sample(jax.random.PRNGKey(0), blueprint.narrow({"pose": {"yaw": 0.0}}))
    return tuple(np.round(np.asarray(blueprint.structural_params(p).axis_dir), 3).tolist())


def test_each_held_out_part_moves_as_a_training_part_of_its_class():
    """Every held-out part moves as some training part of its class does: the pot's lid
    slides up as the window's sash and the kettle's knobbed lid do (a drawer slides toward
    the robot)."""
    for held_out in library.categories("test"):
        alike = [c for c in library.categories("train") if c in EXPECTED
                 and EXPECTED[c] == EXPECTED[held_out]
                 and np.allclose(np.abs(_joint_axis(c)), np.abs(_joint_axis(held_out)))]
        assert alike, held_out
    assert _joint_axis("kitchen_pot") == _joint_axis("window") == _joint_axis("kettle") == (
        0.0, 0.0, 1.0)
    pot, kettle = (library.get(library.CATEGORIES[c].concept) for c in ("kitchen_pot", "kettle"))
    assert type(pot.handle) is type(kettle.handle)


def test_part_boxes_bound_the_body_and_the_handle():
    drawer = library.get("prismatic_drawer")
    p = drawer.sample(jax.random.PRNGKey(0))
    center, half = classes.part_boxes(drawer, p)
    front = drawer.part_specs(p)[0].geoms["part_front"]
    # The body box holds the front panel; the handle box sits in front of it (-x).
    np.testing.assert_array_less(np.abs(front.pos - center[0]) + front.size, half[0] + 1e-6)
    assert float(center[1, 0] + half[1, 0]) <= float(front.pos[0] - front.size[0]) + 1e-6


@pytest.mark.parametrize("category", ["drawer", *(pytest.param(c, marks=pytest.mark.heavy)
                                                 for c in ("door", "kitchen_pot", "bucket"))])
def test_the_true_generic_part_explains_the_points(category):
    """Points on the part lie within a few mm of its generic boxes at P_k^0 (the boxes are
    looser than the geoms: the floor of the class's shape); a P_k^0 a fifth of the range off
    is worse."""
    d = {k: jnp.asarray(v) for k, v in dataset.generate(category, 4, seed=0, cfg=SMALL).items()}
    truth = st.generic_labels(d)
    revolute = d["concept_class"] != classes.SLIDE
    distance = jax.vmap(metrics.box_surface_distance)
    seen = np.asarray(d["visible"] > 0)
    floor = distance(truth, revolute, d["p_k0"], d["points"])[seen]
    span = d["joint_range"][:, 1] - d["joint_range"][:, 0]
    off = distance(truth, revolute, d["p_k0"] + 0.2 * span, d["points"])[seen]
    assert float(jnp.mean(floor)) < 6e-3
    assert float(jnp.mean(off)) > float(jnp.mean(floor)) + 5e-3


def _nearest(true: Grasps, generic: Grasps) -> tuple[np.ndarray, np.ndarray]:
    """For each true grasp, the distance (m) to the nearest generic grasp by position and the
    angle (°) to the nearest by orientation among those within 2 cm of it."""
    d = np.linalg.norm(np.asarray(true.pos)[:, None] - np.asarray(generic.pos)[None], axis=-1)
    dot = np.abs(np.asarray(true.quat) @ np.asarray(generic.quat).T)
    angle = np.degrees(2 * np.arccos(np.clip(dot, 0.0, 1.0)))
    return d.min(1), np.where(d < d.min(1, keepdims=True) + 0.02, angle, 360.0).min(1)


@pytest.mark.parametrize("category", sorted(EXPECTED))
def test_the_generic_grasp_set_lies_at_the_handle_s_grasps(category):
    """The G_set a generic part gives (`classes.generic_grasps`, from its handle box alone)
    lies within 2 cm of every grasp of the blueprint's own G_set, at its orientation: the
    class path's affordance, without the category's handle asset."""
    blueprint = library.get(library.CATEGORIES[category].concept)
    for seed in range(3):
        p = blueprint.sample(jax.random.PRNGKey(seed))
        ps = blueprint.structural_params(p)
        true = blueprint.grasp_set(p, ps, KinematicParams(q=jnp.float32(0.0)))
        generic = classes.generic_grasps(classes.generic_part(blueprint, p))
        assert generic.pos.shape == true.pos.shape
        distance, angle = _nearest(true, generic)
        assert distance.max() < 0.02 and angle.max() < 1.0, (seed, distance, angle)
    # Off the handle box, the set moves with it: a box 5 cm further out (−x) moves it 5 cm.
    part = classes.generic_part(blueprint, p)
    shifted = part.replace(box_center=part.box_center.at[1, 0].add(-0.05))
    moved = classes.generic_grasps(shifted).pos - classes.generic_grasps(part).pos
    np.testing.assert_allclose(np.linalg.norm(moved, axis=-1), 0.05, atol=1e-5)
