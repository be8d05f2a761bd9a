"""The structural head and concept identification: shapes, label encoding, and overfitting a
tiny dataset."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sage_jax import observation
from sage_jax.concepts import classes
from sage_jax.expert import dataset, fit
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

    @jax.jit  # one program (op by op, each primitive would compile on its own)
    def both(points, instruction):
        return (jax.vmap(lambda x, i: st.apply(params, CFG, x, i))(points, instruction),
                jax.vmap(lambda x: st.apply(params, CFG, x))(points))

    out, blind = both(batch["points"], batch["instruction"])
    est = out.estimates
    num_concepts = len(dataset.CONCEPT_IDS)
    assert out.concept_logits.shape == (8, num_concepts)
    # Without the instruction the head still estimates, but does not identify.
    assert blind.concept_logits is None
    np.testing.assert_array_equal(blind.estimates, est)
    assert est.shape == (8, num_concepts, st.OUTPUTS)
    assert out.class_logits.shape == (8, st.NUM_CLASSES)
    assert out.generic.shape == (8, st.NUM_CLASSES, st.GENERIC_OUTPUTS)
    assert out.tokens.shape == (8, 8, 32) and bool(jnp.all((est >= 0) & (est <= 1)))
    u = st.targets(CFG, batch)
    assert bool(jnp.all((u >= 0) & (u <= 1)))
    decoded = jax.vmap(lambda c, e: st.decode(CFG, c, e))(batch["concept"], u)
    valid = st.param_bounds(CFG.concepts)[2][np.asarray(batch["concept"])]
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


@pytest.mark.parametrize(("field", "metric"), [("instruction", "accuracy"),
                                               ("class_instruction", "class_accuracy")])
def test_identification_reads_the_instruction(field, metric):
    """The same drawer clouds, half of them asked as the door's task and labelled so (concept
    and class): only a head that reads the instruction can tell the halves apart."""
    drawers = {k: v[:4] for k, v in _tiny().items()}
    door = dataset.CONCEPT_IDS.index("revolute_door")
    batch = {k: jnp.concatenate([v, v]) for k, v in drawers.items()}
    batch["concept"] = batch["concept"].at[4:].set(door)
    batch["concept_class"] = batch["concept_class"].at[4:].set(classes.VERTICAL_HINGE)
    batch["instruction"] = batch["instruction"].at[4:].set(observation.tokenize("open the door"))
    accuracy = {}
    for reads in (True, False):
        cfg = dataclasses.replace(CFG, **{"instruction": False, "class_instruction": False,
                                          field: reads})
        params = st.init(jax.random.PRNGKey(0), cfg)
        optimizer = optax.adam(3e-3)
        opt_state, step = optimizer.init(params), st.train_step(optimizer, cfg)
        for _ in range(150):
            params, opt_state, metrics = step(params, opt_state, batch)
        accuracy[reads] = float(metrics[metric])
    assert accuracy == {True: 1.0, False: 0.5}


def test_learning_rate_warms_up_linearly_then_decays():
    from sage_jax.expert import pretrain

    warm = pretrain.learning_rate_schedule(
        pretrain.PretrainConfig(steps=100, learning_rate=1e-3, warmup_steps=10))
    np.testing.assert_allclose([float(warm(i)) for i in (0, 5, 10)], [0.0, 5e-4, 1e-3],
                               rtol=1e-5)
    assert float(warm(55)) == pytest.approx(5e-4, rel=1e-4)  # half-way down the cosine
    cold = pretrain.learning_rate_schedule(pretrain.PretrainConfig(steps=100, learning_rate=1e-3))
    assert float(cold(0)) == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="warmup_steps=100 must lie in"):
        pretrain.learning_rate_schedule(pretrain.PretrainConfig(steps=100, warmup_steps=100))


@pytest.mark.heavy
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
    points, words = jnp.asarray(data["points"][:2]), jnp.asarray(data["instruction"][:2])
    ours = jax.vmap(lambda x, i: st.apply(params, CFG, x, i))(points, words)
    back = jax.vmap(lambda x, i: st.apply(loaded, CFG, x, i))(points, words)
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(ours), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)
    report = pretrain.evaluate(loaded, CFG, data, fit.FitConfig(steps=2))
    assert report["drawer"]["split"] == "train" and report["bucket"]["split"] == "test"
    assert report["drawer"]["class"] == "slide"
    assert report["bucket"]["class"] == "horizontal_hinge"
    for row in report.values():
        assert 0.0 <= row["accuracy_pct"] <= 100.0 and np.isfinite(row["distance_mm"])
        assert 0.0 <= row["class_accuracy_pct"] <= 100.0
        assert np.isfinite(row["class_distance_mm"]) and np.isfinite(row["class_floor_mm"])
        assert abs(sum(row["classes_predicted"].values()) - 1.0) < 1e-6
        for key in ("distance_mm", "class_distance_mm", "axis_error_deg", "part_position_mm"):
            assert np.isfinite(row[key]) and np.isfinite(row[f"fit_{key}"]), key
    # A slide has no hinge line; the bucket's handle does.
    assert np.isnan(report["drawer"]["axis_offset_mm"])
    assert np.isfinite(report["bucket"]["fit_axis_offset_mm"])
    averages = pretrain.split_averages(report)
    assert averages["test"]["class_accuracy_pct"] == report["bucket"]["class_accuracy_pct"]
    assert np.isnan(averages["train"]["axis_offset_mm"])  # the drawer is the split's only one


def test_a_head_keeps_the_concepts_it_was_trained_on(tmp_path):
    """A head saved before concepts joined the library loads with its own vocabulary: its
    labels, bounds and estimates index that, and a category of a concept it lacks is left
    out of its report."""
    from sage_jax.expert import pretrain

    older = dataclasses.replace(CFG, concepts=tuple(
        c for c in dataset.CONCEPT_IDS if c not in ("bucket", "revolute_door")))
    st.save(tmp_path, 0, st.init(jax.random.PRNGKey(0), older), older, SMALL)
    loaded, model, _ = st.load(tmp_path)
    assert model == older and loaded["identify"]["layer1"]["w"].shape[-1] == len(older.concepts)
    with pytest.raises(ValueError, match="does not know the concept 'revolute_door'"):
        model.concept_index("revolute_door")
    drawer = model.concept_index("prismatic_drawer")
    assert drawer == dataset.CONCEPT_IDS.index("prismatic_drawer") - 1
    batch = {k: v[:4] for k, v in _tiny().items()}  # the drawers
    labels = {**batch, "concept": jnp.full(4, drawer)}
    decoded = jax.vmap(lambda e: st.decode(model, drawer, e))(st.targets(model, labels))
    real = st.param_bounds(model.concepts)[2][drawer]
    np.testing.assert_allclose(np.asarray(decoded)[:, real], np.asarray(batch["params"])[:, real],
                               rtol=1e-5, atol=1e-6)
    data = {k: np.asarray(v) for k, v in _tiny().items()}
    data["category"] = np.repeat(["drawer", "door"], 4)
    assert sorted(pretrain.evaluate(loaded, model, data)) == ["drawer"]
    with pytest.raises(ValueError, match="the head to train has"):
        pretrain.train(pretrain.PretrainConfig(steps=1, batch=2), older, data, log_every=0)


def test_the_committed_experts_load_with_their_own_concepts():
    """Heads saved before the library's window and before identification read the instruction,
    and one saved before the class head could, load as they were trained."""
    for path in ("pretrained/concept_expert_h100_32", "experiments/results/expert_cpu32"):
        params, model, _ = st.load(path)
        assert "sliding_window" not in model.concepts and len(model.concepts) == 8
        assert not model.instruction and "words" not in params
    # Saved with the kettle, identifying from the instruction, before the class head could.
    params, model, _ = st.load("experiments/results/expert_cpu32_kettle")
    assert "kettle" in model.concepts and len(model.concepts) == 10
    assert model.instruction and not model.class_instruction and "words" in params


def test_loading_names_a_directory_that_is_not_an_expert(tmp_path):
    from sage_jax.io.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="not a concept-expert checkpoint"):
        st.load(tmp_path)
    st.save(tmp_path, 0, st.init(jax.random.PRNGKey(0), CFG), CFG, SMALL)
    meta = tmp_path / st.CONFIG_FILE
    meta.write_text(meta.read_text().replace('"bucket"', '"pail"'))
    with pytest.raises(CheckpointError, match="trained on concepts"):
        st.load(tmp_path)
