"""The structural head and concept identification: shapes, label encoding, and overfitting a
tiny dataset."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sage_jax.expert import dataset
from sage_jax.expert import structural as st
from sage_jax.nn.point_encoder import PointEncoderConfig

CFG = st.StructuralConfig(PointEncoderConfig(groups=8, group_size=8, dim=32, depth=1, heads=2),
                          hidden=64)
SMALL = dataset.DatasetConfig(num_points=64, resolution=16, noise_std=0.0)


@functools.cache
def _tiny():
    parts = [dataset.generate(c, 4, seed=1, cfg=SMALL) for c in ("drawer", "door")]
    return {k: jnp.asarray(np.concatenate([p[k] for p in parts])) for k in parts[0]}


def test_outputs_under_vmap_and_label_round_trip():
    batch = _tiny()
    params = st.init(jax.random.PRNGKey(0), CFG)
    out = jax.vmap(lambda x: st.apply(params, CFG, x))(batch["points"])
    est = out.estimates
    assert out.concept_logits.shape == (8, st.NUM_CONCEPTS)
    assert est.shape == (8, st.NUM_CONCEPTS, st.OUTPUTS)
    assert out.class_logits.shape == (8, st.NUM_CLASSES)
    assert out.generic.shape == (8, st.NUM_CLASSES, st.GENERIC_OUTPUTS)
    assert out.tokens.shape == (8, 8, 32) and bool(jnp.all((est >= 0) & (est <= 1)))
    u = st.targets(batch)
    assert bool(jnp.all((u >= 0) & (u <= 1)))
    decoded = jax.vmap(st.decode)(batch["concept"], u)
    valid = st.PARAM_VALID[np.asarray(batch["concept"])]
    np.testing.assert_allclose(np.asarray(decoded)[valid], np.asarray(batch["params"])[valid],
                               rtol=1e-5, atol=1e-6)
    # The generic labels survive encode -> decode (the centroid is the cloud's).
    centroid = jnp.mean(batch["points"], axis=1)
    part, u_q = jax.vmap(st.decode_generic)(st.generic_targets(batch), batch["concept_class"],
                                            centroid)
    truth = st.generic_labels(batch)
    for a, b in zip(jax.tree.leaves(part), jax.tree.leaves(truth), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    span = batch["joint_range"][:, 1] - batch["joint_range"][:, 0]
    np.testing.assert_allclose(batch["joint_range"][:, 0] + u_q * span, batch["p_k0"],
                               rtol=1e-5, atol=1e-5)


def test_heads_overfit_a_tiny_dataset():
    batch = _tiny()
    params = st.init(jax.random.PRNGKey(0), CFG)
    optimizer = optax.adam(3e-3)
    opt_state = optimizer.init(params)
    step = st.train_step(optimizer, CFG)
    _, first = st.loss(params, CFG, batch)
    for _ in range(300):
        params, opt_state, metrics = step(params, opt_state, batch)
    assert float(metrics["accuracy"]) == 1.0 and float(metrics["class_accuracy"]) == 1.0
    assert float(metrics["estimate_loss"]) < 0.1 * float(first["estimate_loss"])
    assert float(metrics["generic_loss"]) < 0.1 * float(first["generic_loss"])


def test_pretrain_checkpoint_round_trip_and_report(tmp_path):
    from sage_jax.expert import pretrain

    parts = []
    for category in ("drawer", "bucket"):
        d = dataset.generate(category, 4, seed=2, cfg=SMALL)
        d["category"] = np.full(4, category)
        parts.append(d)
    data = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    cfg = pretrain.PretrainConfig(steps=3, batch=4)
    params = pretrain.train(cfg, CFG, data, log_every=0)
    st.save(tmp_path, cfg.steps, params, CFG, SMALL)
    loaded, model, clouds = st.load(tmp_path)
    assert model == CFG and clouds == SMALL
    points = jnp.asarray(data["points"][:2])
    ours = jax.vmap(lambda x: st.apply(params, CFG, x))(points)
    back = jax.vmap(lambda x: st.apply(loaded, CFG, x))(points)
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(ours), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)
    report = pretrain.evaluate(loaded, CFG, data)
    assert report["drawer"]["split"] == "train" and report["bucket"]["split"] == "test"
    assert report["drawer"]["class"] == "slide"
    assert report["bucket"]["class"] == "horizontal_hinge"
    for row in report.values():
        assert 0.0 <= row["accuracy_pct"] <= 100.0 and np.isfinite(row["distance_mm"])
        assert 0.0 <= row["class_accuracy_pct"] <= 100.0
        assert np.isfinite(row["class_distance_mm"]) and np.isfinite(row["class_floor_mm"])
        assert abs(sum(row["classes_predicted"].values()) - 1.0) < 1e-6
    averages = pretrain.split_averages(report)
    assert averages["test"]["class_accuracy_pct"] == report["bucket"]["class_accuracy_pct"]


def test_loading_names_a_directory_that_is_not_an_expert(tmp_path):
    from sage_jax.io.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="not a concept-expert checkpoint"):
        st.load(tmp_path)
    st.save(tmp_path, 0, st.init(jax.random.PRNGKey(0), CFG), CFG, SMALL)
    meta = tmp_path / st.CONFIG_FILE
    meta.write_text(meta.read_text().replace('"bucket"', '"pail"'))
    with pytest.raises(CheckpointError, match="trained on concepts"):
        st.load(tmp_path)
