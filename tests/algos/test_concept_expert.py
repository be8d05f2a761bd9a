"""The concept expert in training: a pre-trained structural head loaded from its checkpoint,
the dynamic head supervised by the simulator's P_k^t, and `sage.params` choosing which
parameters guide the rewards and v*."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.algos import config
from sage_jax.algos.config import GRPOConfig, SageConfig, TrainConfig
from sage_jax.algos.trainer import Trainer
from sage_jax.expert import structural as st
from sage_jax.expert.dataset import DatasetConfig
from sage_jax.expert.tracker import TrackerConfig
from sage_jax.nn.point_encoder import PointEncoderConfig
from sage_jax.policy.state_policy import StatePolicyConfig
from sage_jax.policy.vla import VLAConfig
from sage_jax.sim.env import EnvConfig

HEAD = st.StructuralConfig(PointEncoderConfig(groups=8, group_size=8, dim=24, depth=1, heads=2),
                           hidden=16)


@pytest.fixture(scope="module")
def expert_dir(tmp_path_factory):
    """A structural head 'pre-trained' for 0 steps, saved as pretrain saves it."""
    directory = tmp_path_factory.mktemp("expert")
    st.save(directory, 0, st.init(jax.random.PRNGKey(0), HEAD), HEAD,
            DatasetConfig(num_points=64, resolution=16))
    return str(directory)


def _config(expert, params="auto", task="drawer", **sage):
    return TrainConfig(task=task, num_envs=4, total_steps=4 * 5 * 2, warmup="none",
                       env=EnvConfig(episode_steps=5, camera=True, camera_width=16,
                                     camera_height=16, object_points=64),
                       sage=SageConfig(expert=expert, params=params, **sage),
                       policy=StatePolicyConfig(kind="vla"),
                       vla=VLAConfig(dim=16, depth=2, heads=2, patch=8),
                       tracker=TrackerConfig(dim=16, depth=1, heads=2),
                       algo=GRPOConfig(group_size=2, epochs=1, minibatches=2))


@functools.cache
def _trainer(expert, params, align=False):
    return Trainer(_config(expert, params, align=align))


def test_the_trainer_loads_the_pretrained_head(expert_dir):
    trainer = _trainer(expert_dir, "auto")
    saved, _, _ = st.load(expert_dir)
    loaded = jax.tree.leaves(trainer.concept_expert.structural)
    for a, b in zip(loaded, jax.tree.leaves(saved), strict=True):
        np.testing.assert_array_equal(a, b)
    assert trainer.cfg.sage.guidance == "estimated" and trainer.env.reward.log_tracking


@pytest.mark.heavy
def test_a_sage_iteration_trains_the_dynamic_head_and_logs_its_error(expert_dir):
    trainer = _trainer(expert_dir, "estimated", align=True)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    after, metrics = jax.jit(trainer.iteration)(runner)
    assert 0.0 < float(metrics["loss_track"]) < 1.0
    # L_align against the expert's frozen encoder (patch tokens of width its dim).
    assert 0.0 < float(metrics["loss_align"]) < 2.0
    assert runner.params["adapter"]["mlp"]["layer1"]["w"].shape[-1] == HEAD.encoder.dim
    assert 0.0 < float(metrics["reward/tracking_error"]) < 1.0
    moved = jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()),
                         runner.params["tracker"], after.params["tracker"])
    assert min(jax.tree.leaves(moved)) > 0
    # The structural head is frozen: it is not among the trained parameters.
    assert "structural" not in after.params
    guided = jax.jit(trainer.guide)(after.params, after.env_state)
    info = guided.info
    assert bool(jnp.all(info.guide.tracked))
    # The guided observation carries the first frame's instance the losses read.
    own, tokens = jax.vmap(trainer.concept_expert.instance)(guided.obs["object_points"])
    np.testing.assert_allclose(guided.obs["object_estimate"], own, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(guided.obs["object_tokens"], tokens, rtol=1e-5, atol=1e-6)
    # An untrained head's P_s is not the simulator's.
    assert not np.allclose(info.guide.p_s.part_pos, info.p_s.part_pos, atol=1e-3)


def test_the_guide_estimates_each_episode_once_from_its_first_frame(expert_dir):
    """The structural head reads an episode's first frame once: a later step carries its
    instance (estimate, tokens, P_s, G_set) and moves only P_k^t, whatever its points say;
    a step where an episode starts estimates that episode alone anew."""
    trainer = _trainer(expert_dir, "estimated")
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    first = runner.env_state  # guided at the reset
    moved = first.obs["object_points"] * jnp.array([1.5, 0.7, 1.2])  # another shape
    guide = jax.jit(trainer.guide)
    later = first.replace(obs={**first.obs, "object_points": moved},
                          info=first.info.replace(step=jnp.array([3, 3, 0, 3], jnp.int32)))
    guided = jax.tree.map(np.asarray, guide(runner.params, later))
    own, tokens = jax.vmap(trainer.concept_expert.instance)(moved)
    first = jax.tree.map(np.asarray, first)
    for key, fresh in (("object_estimate", own), ("object_tokens", tokens)):
        np.testing.assert_array_equal(guided.obs[key][[0, 1, 3]], first.obs[key][[0, 1, 3]])
        np.testing.assert_allclose(guided.obs[key][2], fresh[2], rtol=1e-5, atol=1e-6)
        assert not np.allclose(fresh[0], first.obs[key][0], atol=1e-4)
    kept, new = guided.info.guide.p_s.part_pos, trainer.guide._guides(
        own, jnp.zeros(4), later.info).p_s.part_pos
    np.testing.assert_array_equal(kept[[0, 1, 3]], first.info.guide.p_s.part_pos[[0, 1, 3]])
    np.testing.assert_allclose(kept[2], new[2], atol=1e-6)
    lo, hi = first.info.guide.p_s.joint_range[:, 0], first.info.guide.p_s.joint_range[:, 1]
    fraction = (guided.info.guide.q - lo) / (hi - lo)
    assert np.all((fraction >= 0) & (fraction <= 1))


def test_params_mode_picks_the_guides_source(expert_dir, env_fns):
    from sage_jax.expert.concept_expert import ConceptExpert
    from sage_jax.expert.fit import FitConfig

    env, reset, _ = env_fns("drawer", camera=True, camera_width=16, camera_height=16,
                            object_points=64)
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    info, points = state.info, state.obs["object_points"]
    fraction = jnp.array([0.25, 0.75])
    expected = {"estimated": (False, False, True), "gt_k": (False, True, False),
                "gt_all": (True, True, False)}
    experts = {mode: ConceptExpert(expert_dir, env.blueprint.name, mode, TrackerConfig())
               for mode in expected}

    @jax.jit
    def guides(points, info):  # one program for the three modes
        def guide(expert):
            own, _ = jax.vmap(expert.instance)(points)
            return jax.vmap(lambda o, f, i: expert.guide(env.blueprint, o, f, i.params, i.p_s,
                                                         i.q0))(own, fraction, info)
        return {mode: guide(expert) for mode, expert in experts.items()}

    for mode, guide in guides(points, info).items():
        same_p_s = np.allclose(guide.p_s.part_pos, info.p_s.part_pos, atol=1e-6)
        same_q0 = np.allclose(guide.q0, info.q0, atol=1e-6)
        assert (same_p_s, same_q0, bool(jnp.all(guide.tracked))) == expected[mode], mode
        # Every mode carries the tracked P_k^t, placed in the guide's joint range.
        lo, hi = guide.p_s.joint_range[:, 0], guide.p_s.joint_range[:, 1]
        np.testing.assert_allclose(guide.q, lo + fraction * (hi - lo), rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="does not know the concept 'urdf_object'"):
        ConceptExpert(expert_dir, "urdf_object", "estimated", TrackerConfig())
    with pytest.raises(ValueError, match="'bucket' is held out of the concept expert's"):
        ConceptExpert(expert_dir, "bucket", "gt_k", TrackerConfig(), path="concept")
    with pytest.raises(ValueError, match="sage.path 'part' unknown"):
        ConceptExpert(expert_dir, "bucket", "gt_k", TrackerConfig(), path="part")
    # Fitted to the first frame, a held-out concept's own instance may guide; by default
    # its class's guides.
    assert ConceptExpert(expert_dir, "bucket", "estimated", TrackerConfig(),
                         FitConfig(steps=10), path="concept").held_out
    assert ConceptExpert(expert_dir, "bucket", "gt_k", TrackerConfig()).path == "class"
    assert ConceptExpert(expert_dir, "prismatic_drawer", "gt_k",
                         TrackerConfig()).path == "concept"
    assert ConceptExpert(expert_dir, "bucket", "gt_all", TrackerConfig()).mode == "gt_all"


def test_the_class_path_guides_by_the_identified_class_s_generic_part(expert_dir, env_fns):
    """`sage.path=class`: the first frame's estimate is the class the head names, the cloud's
    centroid and that class's generic estimate; the guide is the generic part it decodes to
    (P_s, G_set from its handle box), its P_k^0 from the estimate under `estimated`."""
    from sage_jax.concepts import classes
    from sage_jax.expert.concept_expert import CLASS_OUTPUTS, ConceptExpert

    env, reset, _ = env_fns("bucket", camera=True, camera_width=16, camera_height=16,
                            object_points=64)
    state = reset(jax.random.split(jax.random.PRNGKey(2), 2))
    info, points = state.info, state.obs["object_points"]
    expert = ConceptExpert(expert_dir, env.blueprint.name, "estimated", TrackerConfig())
    saved, cfg, _ = st.load(expert_dir)

    @jax.jit
    def run(points, info):
        own, _ = jax.vmap(expert.instance)(points)
        guide = jax.vmap(lambda o, i: expert.guide(env.blueprint, o, jnp.float32(0.5),
                                                   i.params, i.p_s, i.q0))(own, info)
        return own, guide, jax.vmap(lambda x: st.apply(saved, cfg, x))(points)

    own, guide, out = run(points, info)
    assert own.shape == (2, CLASS_OUTPUTS) == (2, expert.estimate_dim)
    for b in range(2):
        named = int(np.argmax(out.class_logits[b]))
        part, u0 = st.decode_generic(out.generic[b, named], jnp.int32(named), out.centroid[b])
        lo, hi = part.joint_range
        assert bool(guide.p_s.revolute[b]) == (named != classes.SLIDE)
        np.testing.assert_allclose(guide.p_s.axis_origin[b], part.origin, atol=1e-6)
        np.testing.assert_allclose(guide.q0[b], lo + u0 * (max(hi, lo + 0.01) - lo),
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(guide.grasps.pos[b], classes.generic_grasps(part).pos,
                                   atol=1e-6)
    assert not np.allclose(guide.p_s.axis_origin, info.p_s.axis_origin, atol=1e-3)


@pytest.mark.heavy
def test_the_guide_fits_each_episode_once_and_keeps_it(expert_dir):
    """sage.fit_steps: an episode's instance is fitted to its first frame's points at its
    first step (all envs when all start; else at most fit_share of the batch, 1 of 4 here)
    and kept to its end."""
    from sage_jax.expert import fit

    trainer = Trainer(_config(expert_dir, "estimated", fit_steps=100, fit_share=0.25))
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    guide = jax.jit(trainer.guide)
    first = runner.env_state  # guided at the reset: every env starts an episode
    expert, points = trainer.concept_expert, first.obs["object_points"]
    own = first.obs["object_estimate"]
    fitted = jax.vmap(expert.fit)(own, points)
    part_pos = lambda estimates: np.asarray(trainer.guide._guides(  # noqa: E731
        estimates, jnp.zeros(4), first.info).p_s.part_pos)
    np.testing.assert_allclose(first.info.guide.p_s.part_pos, part_pos(fitted), atol=1e-5)
    # Env 1 is 3 steps into its episode (its guide stays); the others start one, and only
    # the first of them is fitted.
    later = runner.env_state.replace(info=runner.env_state.info.replace(
        step=jnp.array([0, 3, 0, 0], jnp.int32)))
    guides = np.asarray(guide(runner.params, later).info.guide.p_s.part_pos)
    np.testing.assert_allclose(guides[1], later.info.guide.p_s.part_pos[1], atol=1e-6)
    np.testing.assert_allclose(guides[0], part_pos(fitted)[0], atol=1e-5)
    np.testing.assert_allclose(guides[2:], part_pos(own)[2:], atol=1e-5)
    # The fitted instance lies closer to the points than the (untrained) head's.
    distance = jax.vmap(functools.partial(fit.concept_distance, expert.cfg, expert.concept_id))
    head, ours = np.asarray(distance(own, points)), np.asarray(distance(fitted, points))
    assert np.all(ours < 0.7 * head), (head, ours)


@pytest.mark.heavy
def test_a_held_out_task_runs_guided_by_its_class(expert_dir):
    """The bucket's concept is held out of pre-training: `sage.params=estimated` runs there
    through the class path (the default for it), every episode's generic part registered onto
    its first frame, closer to the points than the head's; guiding by the bucket's own
    untrained concept needs every episode fitted."""
    from sage_jax.expert import fit
    from sage_jax.expert.concept_expert import split_class_estimate

    with pytest.raises(ValueError, match="set sage.fit_share=1"):
        Trainer(_config(expert_dir, "estimated", task="bucket", path="concept", fit_steps=50,
                        fit_share=0.5))
    trainer = Trainer(_config(expert_dir, "estimated", task="bucket", fit_steps=50,
                              fit_share=1.0))
    assert trainer.concept_expert.path == "class"
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    _, metrics_ = jax.jit(trainer.iteration)(runner)
    assert np.isfinite(float(metrics_["loss_track"]))
    assert np.isfinite(float(metrics_["reward/phi_afford"]))
    first = runner.env_state  # guided at the reset
    expert, points, info = trainer.concept_expert, first.obs["object_points"], first.info

    def distance(own, x):
        concept_class, centroid, generic = split_class_estimate(own)
        return fit.class_distance(generic, concept_class, centroid, x)

    head = jax.vmap(distance)(first.obs["object_estimate"], points)
    fitted = jax.vmap(expert.fit)(first.obs["object_estimate"], points)
    # Rigid (origin and heading), the fit of an untrained head's part closes a part of the gap.
    assert np.all(np.asarray(jax.vmap(distance)(fitted, points)) < 0.85 * np.asarray(head))
    np.testing.assert_allclose(info.guide.p_s.axis_origin,
                               trainer.guide._guides(fitted, jnp.zeros(4), info).p_s.axis_origin,
                               atol=1e-5)
    assert bool(jnp.all(info.guide.tracked))


def test_config_errors_name_what_the_expert_needs(expert_dir):
    with pytest.raises(ValueError, match="sage.params=estimated needs the concept expert"):
        TrainConfig(sage=SageConfig(params="estimated"))
    with pytest.raises(ValueError, match="sage.params 'exact' unknown"):
        TrainConfig(sage=SageConfig(params="exact"))
    with pytest.raises(ValueError, match="sage.fit_steps must be >= 0"):
        TrainConfig(sage=SageConfig(fit_share=0.0))
    with pytest.raises(ValueError, match="policy.kind=vla and env.camera=true"):
        TrainConfig(sage=SageConfig(expert=expert_dir))
    assert TrainConfig().sage.guidance == "gt_all"


def test_a_config_from_the_cli_reaches_the_expert(expert_dir):
    cfg = config.from_mapping({"task": "drawer", "algo": {"name": "grpo"},
                             "env": {"camera": True},
                             "sage": {"expert": expert_dir, "params": "gt_k"},
                             "policy": {"kind": "vla"}, "tracker": {"depth": 5}})
    assert (cfg.sage.guidance, cfg.tracker.depth) == ("gt_k", 5)
    with pytest.raises(config.ConfigError, match="tracker.width"):
        config.from_mapping({"tracker": {"width": 3}})


@pytest.mark.heavy
def test_rollout_logs_carry_the_tracked_p_k_and_its_error(expert_dir, tmp_path):
    from sage_jax.algos import loop
    from sage_jax.io import mcap

    trainer = _trainer(expert_dir, "estimated")
    params = jax.jit(trainer.init)(jax.random.PRNGKey(2)).params
    recording = loop.recorder_of(trainer)(jax.random.split(jax.random.PRNGKey(3), 2), params)
    steps = mcap.read(mcap.write(tmp_path / "log.mcap", recording))
    span = recording.concept["joint_range"][:, 1] - recording.concept["joint_range"][:, 0]
    assert steps["p_k_estimated"].shape == steps["p_k"].shape == (4, 2)
    # Each row's error is its own: the estimate on that row's observation against its P_k^t.
    np.testing.assert_allclose(steps["tracking_error"],
                               np.abs(steps["p_k_estimated"] - steps["p_k"]) / span,
                               rtol=1e-4, atol=1e-6)
    assert float(np.max(steps["tracking_error"])) > 0


def test_the_sage_loss_runs_the_vla_once_per_minibatch(expert_dir, monkeypatch):
    """The RL objective, L_align and the dynamic head's supervision share one forward pass."""
    from sage_jax.algos import ppo
    from sage_jax.algos.trainer import TEACHER

    trainer = _trainer(expert_dir, "estimated", align=True)
    runner = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    obs = jax.eval_shape(trainer.guide, runner.params, runner.env_state).obs
    # As the RL iteration hands the loss its batch: with the teacher's features.
    obs = {**obs, TEACHER: jax.eval_shape(trainer._teacher_features, obs["depth"])}
    n = trainer.cfg.num_envs
    vector = jax.ShapeDtypeStruct((n,), jnp.float32)
    batch = ppo.Batch(obs=obs, action=jax.ShapeDtypeStruct((n, trainer.env.action_size),
                                                           jnp.float32),
                      log_prob=vector, advantage=vector, target=vector, value=vector,
                      v_star=jax.ShapeDtypeStruct((n, 3), jnp.float32),
                      kcs_mask=jax.ShapeDtypeStruct((n,), jnp.bool_))
    calls = []
    features = trainer.vla.features

    def counted(*args):
        calls.append(1)
        return features(*args)

    monkeypatch.setattr(trainer.vla, "features", counted)
    loss = jax.grad(lambda p, b: trainer._loss(p, b, trainer.hyper, jnp.float32(0.5))[0])
    jax.make_jaxpr(loss)(runner.params, batch)
    assert len(calls) == 1


def test_the_ablation_s_arms_are_one_population(expert_dir):
    """`sweep.sage.params`: the arms that differ in what guides share one program; each
    member's guide is its own arm's (the estimate, tracked; the simulator's), and an arm a
    held-out concept cannot take is refused by name."""
    from sage_jax.algos.config import SweepConfig
    from sage_jax.algos.population import Population

    arms = SweepConfig(values=(("sage.params", ("estimated", "gt_all")),))
    cfg = dataclasses.replace(_config(expert_dir), sweep=arms)
    members = Population(cfg)
    np.testing.assert_array_equal(members.hyper["sage.params"], [0.0, 2.0])
    assert "sage.params" not in config.hyper_of(TrainConfig())  # no expert: nothing to pick
    runner = jax.jit(members.init)(members.keys)
    guide, info = runner.env_state.info.guide, runner.env_state.info
    assert np.asarray(guide.tracked).tolist() == [[True, True], [False, False]]
    np.testing.assert_allclose(guide.p_s.part_pos[1], info.p_s.part_pos[1], atol=1e-6)
    assert not np.allclose(guide.p_s.part_pos[0], info.p_s.part_pos[0], atol=1e-3)
    held_out = dataclasses.replace(_config(expert_dir, "gt_all", task="bucket", path="concept"),
                                   sweep=arms)
    with pytest.raises(ValueError, match="'bucket' is held out"):
        Population(held_out)
