"""The VLA stand-in: tokens, shapes under vmap, F_VLA from the middle layer, v* conditioning."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax import observation, tasks
from sage_jax.observation import HANDLE, PART
from sage_jax.policy.vla import NUM_LABELS, PIXEL_FEATURES, VLA, VLAConfig, _patches

SHAPES_VISION = {"proprio": (14,), "privileged": (11,), "depth": (16, 16), "seg": (16, 16)}
SHAPES_STATE = {"proprio": (14,), "privileged": (11,)}
SHAPES_WRIST = {**SHAPES_VISION, "wrist_depth": (16, 16), "wrist_seg": (16, 16)}


def _obs(shapes, batch, key=0):
    keys = jax.random.split(jax.random.PRNGKey(key), len(shapes))
    out = {}
    for k, (name, shape) in zip(keys, sorted(shapes.items()), strict=True):
        if name.endswith("seg"):
            out[name] = jax.random.randint(k, (batch, *shape), 0, 6)
        else:
            out[name] = jax.random.normal(k, (batch, *shape))
    return out


def test_patch_features_place_the_handle_pixel_and_its_depth():
    """A handle pixel's depth reaches its patch's features at that pixel, in the handle's
    masked-depth channel: a per-patch label histogram would lose where in the patch it is."""
    depth = jnp.full((8, 8), 0.9).at[5, 2].set(0.7)
    seg = jnp.full((8, 8), PART).at[5, 2].set(HANDLE)
    features = _patches(depth, seg, 4)
    assert features.shape == (4, 16 * PIXEL_FEATURES)
    pixels = np.asarray(features).reshape(4, 16, PIXEL_FEATURES)  # patch, pixel in it, channel
    masked_handle = pixels[..., 1 + NUM_LABELS + HANDLE]
    assert masked_handle[2, 1 * 4 + 2] == pytest.approx(0.7)  # patch (1, 0), pixel (1, 2)
    assert np.count_nonzero(masked_handle) == 1
    assert pixels[2, 1 * 4 + 2, 1 + HANDLE] == 1.0 and pixels[2, 0, 1 + PART] == 1.0


def test_tokenizer_pads_and_marks_unknown_words():
    ids = observation.tokenize("Open the lower drawer, please", 8)
    words = [observation.VOCABULARY[i] for i in ids]
    assert words[:5] == ["open", "the", "lower", "drawer", "<unk>"]
    assert list(ids[5:]) == [observation.PAD] * 3


def test_every_task_instruction_is_in_the_vocabulary():
    for task in (*tasks.TASKS.values(), *tasks.STAGED_TASKS.values()):
        for text in task.instructions:
            assert observation.UNK not in observation.tokenize(text), (task.name, text)


@pytest.mark.parametrize("shapes", [SHAPES_VISION, SHAPES_WRIST, SHAPES_STATE],
                         ids=["vision", "wrist", "state"])
def test_shapes_under_vmap(shapes):
    cfg = VLAConfig(dim=32, depth=3, heads=4, patch=4, feature_layer=2)
    vla = VLA(cfg, ("open the drawer",), shapes)
    params = vla.init(jax.random.PRNGKey(0))
    dist, value, f_vla = jax.jit(jax.vmap(lambda o: vla.apply(params, o)))(_obs(shapes, 3))
    assert dist.mean.shape == (3, 7) and value.shape == (3,)
    assert f_vla.shape == (3, vla.num_tokens, 32)
    assert bool(jnp.all(jnp.isfinite(dist.mean)))
    if shapes is SHAPES_WRIST:  # 16 patch tokens of each camera, 8 words, proprio
        assert vla.num_patches == 16 and vla.num_tokens == 2 * 16 + 8 + 1


def test_the_wrist_image_reaches_the_action():
    vla = VLA(VLAConfig(dim=32, patch=4), ("open the drawer",), SHAPES_WRIST)
    params = vla.init(jax.random.PRNGKey(3))
    obs = jax.tree.map(lambda x: x[0], _obs(SHAPES_WRIST, 1))
    moved = {**obs, "wrist_depth": obs["wrist_depth"] + 1.0}

    @jax.jit  # one program (op by op, each primitive would compile on its own)
    def means_and_grads(p):
        grads = jax.grad(lambda q: vla.apply(q, obs)[0].mean.sum())(p)
        return vla.apply(p, obs)[0].mean, vla.apply(p, moved)[0].mean, grads

    still, shifted, grads = means_and_grads(params)
    assert not np.allclose(still, shifted)
    assert float(jnp.abs(grads["wrist_patches"]["w"]).sum()) > 0


def test_f_vla_is_the_chosen_middle_layer():
    shapes = SHAPES_STATE
    obs = jax.tree.map(lambda x: x[0], _obs(shapes, 1))
    vla1 = VLA(VLAConfig(dim=32, depth=3, feature_layer=1), ("open the door",), shapes)
    vla3 = VLA(VLAConfig(dim=32, depth=3, feature_layer=3), ("open the door",), shapes)
    params = vla1.init(jax.random.PRNGKey(1))
    f1, _ = vla1.features(params, obs)
    f3, final = vla3.features(params, obs)
    assert not np.allclose(f1, f3)
    # The last layer's F_VLA is the final stream before the closing norm.
    np.testing.assert_allclose(jax.vmap(lambda t: (t - t.mean()) / jnp.sqrt(t.var() + 1e-5))(f3),
                               final, atol=1e-4)


def test_action_expert_conditions_on_v_star_and_gradients_flow():
    shapes = SHAPES_VISION
    vla = VLA(VLAConfig(dim=32, patch=4, condition_on_v_star=True), ("open the drawer",), shapes)
    params = vla.init(jax.random.PRNGKey(2))
    params["action"]["layer1"]["w"] = params["action"]["layer1"]["w"] * 100  # visible effect
    obs = jax.tree.map(lambda x: x[0], _obs(shapes, 1))

    @jax.jit  # one program (op by op, each primitive would compile on its own)
    def means_and_grads(p):
        grads = jax.grad(lambda q: vla.apply(q, obs, jnp.ones(3))[0].mean.sum())(p)
        return (vla.apply(p, obs, jnp.array([1.0, 0, 0]))[0].mean,
                vla.apply(p, obs, jnp.array([0.0, 1, 0]))[0].mean, grads)

    a, b, grads = means_and_grads(params)
    assert not np.allclose(a, b)
    assert float(jnp.abs(grads["patches"]["w"]).sum()) > 0


def test_bad_config_is_named():
    with pytest.raises(ValueError, match="feature_layer must be in"):
        VLAConfig(depth=2, feature_layer=3)
    with pytest.raises(ValueError, match="not divisible into 5x5 patches"):
        VLA(VLAConfig(patch=5), ("open",), SHAPES_VISION)


def test_a_detached_critic_leaves_the_shared_features_to_the_actor():
    """With detach_value the value loss reaches the value head alone; without, the trunk."""
    obs = jax.tree.map(lambda x: x[0], _obs(SHAPES_VISION, 1))
    for detach in (True, False):
        vla = VLA(VLAConfig(dim=32, patch=4, detach_value=detach), ("open",), SHAPES_VISION)
        params = vla.init(jax.random.PRNGKey(4))
        grads = jax.grad(lambda p, v=vla: v.apply(p, obs)[1] ** 2)(params)
        trunk = sum(float(jnp.abs(g).sum()) for g in jax.tree.leaves(grads["blocks"]))
        assert float(jnp.abs(grads["value"]["layer0"]["w"]).sum()) > 0
        assert (trunk == 0.0) == detach
