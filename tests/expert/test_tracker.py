"""The dynamic head, and the guide it feeds: shapes under vmap, overfitting, and the env's
guidance following the guide (φ_prog, φ_afford, v*) while success stays the simulator's."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sage_jax.expert import tracker
from sage_jax.expert.metrics import part_surface_distance
from sage_jax.guidance.guide import kcs_target, true_guide

CFG = tracker.TrackerConfig(dim=16, depth=2, heads=2)


def _tiny_dataset():
    """16 observations whose P_k^t fraction the head must read from the VLA tokens (scaled
    into one direction): params, (adapted, tokens, estimate), truth [16]."""
    k_p, k_f, k_t, k_u = jax.random.split(jax.random.PRNGKey(0), 4)
    truth = jax.random.uniform(k_u, (16,))
    adapted = jax.random.normal(k_f, (16, 5, 8)) + truth[:, None, None] * jnp.ones(8)
    inputs = (adapted, jax.random.normal(k_t, (16, 6, 12)), jnp.zeros((16, 4)))
    return tracker.init(k_p, CFG, 8, 12, 4), inputs, truth


def _fit(params, inputs, truth, steps: int):
    """`steps` updates of the tracking loss with the trainer's optimiser (global-norm clip,
    Adam with eps 1e-5); the fitted params and the losses before the first and last updates."""
    def loss(p):
        logits = jax.vmap(lambda a, t, e: tracker.logit(p, CFG, a, t, e))(*inputs)
        return tracker.tracking_loss(logits, truth)[0]

    optimizer = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(3e-3, eps=1e-5))

    @jax.jit
    def fit(p):  # the whole fit as one program
        def step(carry, _):
            p, s = carry
            value, grads = jax.value_and_grad(loss)(p)
            updates, s = optimizer.update(grads, s, p)
            return (optax.apply_updates(p, updates), s), value
        (p, _), values = jax.lax.scan(step, (p, optimizer.init(p)), None, length=steps)
        return p, values[0], values[-1]

    params, first, last = fit(params)
    return params, float(first), float(last)


@jax.jit
def _error(params, inputs, truth) -> jax.Array:
    pred = jax.vmap(lambda a, t, e: tracker.apply(params, CFG, a, t, e))(*inputs)
    return jnp.mean(jnp.abs(pred - truth))


def test_dynamic_head_shapes_under_vmap_and_it_overfits():
    params, inputs, truth = _tiny_dataset()
    out = jax.jit(jax.vmap(lambda a, t, e: tracker.apply(params, CFG, a, t, e)))(*inputs)
    assert out.shape == (16,) and bool(jnp.all((out > 0) & (out < 1)))
    params, first, last = _fit(params, inputs, truth, 300)
    assert last < 0.05 * first and last < 1e-3
    assert _error(params, inputs, truth) < 0.02


def test_a_saturated_head_still_learns():
    """The head's output pinned at 1 (its logit at 20, where σ rounds to 1 in float32) for
    truths spread over [0, 1]: a squared error of σ has no gradient there, the loss has."""
    params, inputs, truth = _tiny_dataset()
    params["head"]["layer1"]["b"] = jnp.full((1,), 20.0)
    assert _error(params, inputs, truth) > 0.4
    params, _, _ = _fit(params, inputs, truth, 300)
    assert _error(params, inputs, truth) < 0.05


def test_tracking_loss_hand_values():
    truth = jnp.array([0.3, 0.2, 1.0])
    logits = jnp.log(jnp.array([0.5, 0.2, 0.9]) / (1 - jnp.array([0.5, 0.2, 0.9])))
    fit, err = tracker.tracking_loss(logits, truth)
    # KL(Bern(y) ‖ Bern(p)) = y·log(y/p) + (1 − y)·log((1 − y)/(1 − p)); 0 where p = y.
    kl = [0.3 * np.log(0.3 / 0.5) + 0.7 * np.log(0.7 / 0.5), 0.0, np.log(1 / 0.9)]
    assert float(fit) == pytest.approx(np.mean(kl), rel=1e-5)
    assert float(err) == pytest.approx((0.2 + 0.0 + 0.1) / 3, rel=1e-5)


def _one(env_fns, name, key=3, **overrides):
    env, reset, _ = env_fns(name, **overrides)
    return env, jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(key), 1)))


def test_guidance_follows_the_guide_and_success_the_simulator(env_fns):
    env, state = _one(env_fns, "drawer")
    terms = jax.jit(env.reward_terms)
    info = state.info
    span = info.p_s.joint_range[1] - info.p_s.joint_range[0]
    true = terms(state.data, info)
    # A tracker that believes the drawer already opened by 40 % of its range.
    believed = info.replace(guide=info.guide.replace(q=info.q0 + 0.4 * span,
                                                     tracked=jnp.asarray(True)))
    tracked = terms(state.data, believed)
    assert float(tracked["phi_prog"]) > float(true["phi_prog"]) + 0.1
    assert float(tracked["success"]) == float(true["success"]) == 0.0
    # The guide's q is ignored when it is not tracked (gt_k, gt_all).
    untracked = terms(state.data, believed.replace(guide=believed.guide.replace(
        tracked=jnp.asarray(False))))
    assert float(untracked["phi_prog"]) == pytest.approx(float(true["phi_prog"]))
    # Its P_s moves G_set and v*: a drawer estimated 10 cm further left.
    params = jax.tree.map(lambda x: x, info.params)
    params["pose"] = {**params["pose"], "y": params["pose"]["y"] + 0.1}
    moved = info.replace(guide=true_guide(env.blueprint, params,
                                          env.blueprint.structural_params(params), info.q0))
    assert float(terms(state.data, moved)["phi_afford"]) != pytest.approx(
        float(true["phi_afford"]))
    flipped = info.replace(guide=info.guide.replace(p_s=info.p_s.replace(
        axis_dir=-info.p_s.axis_dir)))
    v_star = lambda i: kcs_target(env.task.goal_sign, i.guide, *env.tcp_pose(state.data),
                                  env.kinematic_params(state.data, i).q)
    v_true, v_flipped = v_star(info), v_star(flipped)
    np.testing.assert_allclose(v_flipped, -v_true, atol=1e-6)


@pytest.mark.heavy
def test_tracking_error_is_logged_as_a_fraction_of_the_range(env_fns):
    env, reset, step = env_fns("drawer", tracking=True)
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    info = state.info
    span = info.p_s.joint_range[:, 1] - info.p_s.joint_range[:, 0]
    guide = info.guide.replace(q=info.q0 + jnp.array([0.1, -0.25]) * span)
    out = step(state.replace(info=info.replace(guide=guide)), jnp.zeros((2, 7)))
    np.testing.assert_allclose(out.metrics["tracking_error"], [0.1, 0.25], rtol=1e-4)


@pytest.mark.heavy
def test_object_points_are_the_first_frames_target_part(env_fns):
    env, reset, step = env_fns("drawer", camera=True, camera_width=16, camera_height=16,
                               object_points=64)
    state = reset(jax.random.split(jax.random.PRNGKey(2), 2))
    first = np.asarray(state.obs["object_points"])
    assert first.shape == (2, 64, 3) and np.all(np.asarray(state.info.object_visible) > 0)
    for i in range(2):
        one = jax.tree.map(lambda x, i=i: x[i], state)
        d = part_surface_distance(env.blueprint, one.info.params, one.info.q0, first[i])
        assert float(jnp.max(d)) < 2e-3  # on the drawer's front or handle
    # Fixed over the episode while the part moves: the drawer pulled out by 10 cm.
    adr = env._part_qadr[0]
    pulled = state.replace(data=state.data.replace(qpos=state.data.qpos.at[:, adr].add(0.1)))
    later = step(pulled, jnp.zeros((2, 7)))
    assert float(jnp.min(later.data.qpos[:, adr] - state.data.qpos[:, adr])) > 0.05
    assert not np.allclose(np.asarray(later.obs["depth"]), np.asarray(state.obs["depth"]))
    np.testing.assert_array_equal(np.asarray(later.obs["object_points"]), first)
