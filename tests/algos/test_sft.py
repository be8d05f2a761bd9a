"""SFT warm-up: the expert-share schedule, the loss on a hand-made batch, the β-mixture of
expert and student, imitation that learns, and (--runslow) the default command's target."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.algos import config, demos, loop, rollout, sft
from sage_jax.algos.config import GRPOConfig, PPOConfig, SFTConfig, TrainConfig
from sage_jax.algos.trainer import Trainer
from sage_jax.nn.distributions import DiagNormal


def test_expert_share_decays_linearly_then_stays_zero():
    cfg = SFTConfig(iterations=10, expert_fraction=0.5)
    betas = [float(sft.expert_share(i, cfg)) for i in range(10)]
    np.testing.assert_allclose(betas[:6], [1.0, 0.8, 0.6, 0.4, 0.2, 0.0], atol=1e-6)
    assert betas[6:] == [0.0] * 4


def test_sft_loss_hand_values():
    def apply(params, obs):
        n = obs["x"].shape[0]
        return DiagNormal(mean=jnp.zeros((n, 7)), log_std=jnp.zeros((n, 7))), jnp.zeros(n)

    n = 4
    demo = sft.Demo(obs={"x": jnp.zeros((n, 1))}, label=jnp.ones((n, 7)),
                    target=jnp.full((n,), 2.0),
                    v_star=jnp.tile(jnp.array([1.0, 0, 0]), (n, 1)), kcs_mask=jnp.ones(n, bool),
                    reward=jnp.zeros(n), done=jnp.zeros(n, bool), truncated=jnp.zeros(n, bool),
                    metrics={})
    loss, m = sft.sft_loss({}, apply, demo, value_coef=0.5, lambda_kcs=0.5)
    nll = 7 * (0.5 + 0.5 * np.log(2 * np.pi))  # −log N(1; 0, 1) summed over 7 dims
    assert float(m["loss_bc"]) == pytest.approx(nll, rel=1e-6)
    assert float(m["value_loss"]) == pytest.approx(2.0)  # 0.5·(0 − 2)²
    assert float(m["loss_kcs"]) == pytest.approx(1.0)  # a_trans = 0
    assert float(loss) == pytest.approx(nll + 0.5 * 2.0 + 0.5 * 1.0, rel=1e-6)


@pytest.mark.heavy
def test_collect_with_beta_one_replays_the_expert(env_fns):
    """β = 1 replays the expert; at β = 0 the student acts except in the envs the expert
    drives alone, and executes its sample (its mean with `student_mean`, key-independent)."""
    env, reset, _ = env_fns("drawer")
    cfg = TrainConfig(algo=PPOConfig(), num_envs=4, total_steps=400)
    trainer = Trainer(cfg)
    params = trainer._init_params(jax.random.PRNGKey(0))
    keys = jax.random.split(jax.random.PRNGKey(3), 4)

    @jax.jit  # one compile: β, the expert-only envs and the student's action are traced
    def collect(beta, key, expert_envs, student_mean):
        return sft.collect(env, trainer.expert, trainer.apply, params, reset(keys), key,
                           env.config.episode_steps, beta, 0.0, 0.99,
                           student_mean=student_mean, expert_envs=expert_envs)[1]

    def run(beta, key, expert_envs=0, student_mean=False):
        """Every argument passed as an array: jit traces defaults left out apart."""
        return collect(jnp.float32(beta), key, jnp.int32(expert_envs), jnp.bool_(student_mean))

    k1, k2 = jax.random.split(jax.random.PRNGKey(1))
    with_expert = run(1.0, k1)
    _, expert_metrics = demos.run_expert(env, keys)
    # Two compiled programs round differently, and through the grasp's contacts the difference
    # grows: the replay is compared step by step over the approach, then by its outcome.
    approach = slice(0, 12)
    np.testing.assert_allclose(with_expert.metrics["reward"][approach],
                               expert_metrics["reward"][approach], atol=1e-5)
    assert np.all(np.asarray(with_expert.metrics["episode_success"][-1]) == 1.0)
    assert np.all(np.asarray(expert_metrics["episode_success"][-1]) == 1.0)
    # The value target is the discounted return-to-go.
    r = np.asarray(with_expert.reward[:, 0])
    assert float(with_expert.target[-2, 0]) == pytest.approx(r[-2] + 0.99 * r[-1], rel=1e-5)
    # β = 0: the untrained student acts (it does not open the drawer) except in the first two
    # envs, which the expert drives alone; labels stay the expert's.
    with_student = run(0.0, k1, 2)
    np.testing.assert_allclose(with_student.metrics["reward"][approach, :2],
                               expert_metrics["reward"][approach, :2], atol=1e-5)
    np.testing.assert_array_equal(with_student.metrics["episode_success"][-1], [1, 1, 0, 0])
    label = jax.vmap(trainer.expert.act)(reset(keys))
    np.testing.assert_allclose(with_student.label[0], label, atol=1e-6)
    # The student's sample depends on the key, its mean does not.
    proprio = lambda demo: np.asarray(demo.obs["proprio"][:, 2:])
    assert not np.allclose(proprio(with_student), proprio(run(0.0, k2, 2)),
                           atol=1e-4)
    np.testing.assert_allclose(proprio(run(0.0, k1, 2, True)),
                               proprio(run(0.0, k2, 2, True)), atol=1e-6)


@pytest.mark.heavy
def test_imitation_learns_to_open_drawers():
    """A warm-up of 40 iterations at a quarter of the default B (16 of 64): a broken loss,
    update, label or observation leaves the student's mean action far below this (it opens
    84 % of 32 fresh drawers)."""
    cfg = TrainConfig(algo=GRPOConfig(), num_envs=16, total_steps=16 * 100 * 40,
                      sft=SFTConfig(iterations=40))
    trainer = Trainer(cfg)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    step = jax.jit(trainer.sft_iteration)
    for _ in range(trainer.sft_iterations):
        runner, _ = step(runner)
    mean_policy = rollout.mean_action(trainer.apply)
    keys = jax.random.split(jax.random.PRNGKey(99), 32)
    _, m = demos.episode_rollout(trainer.env, mean_policy)(keys, runner.params)
    assert float(np.mean(m["episode_success"][-1])) >= 0.5


@pytest.mark.slow
def test_default_command_reaches_80_percent(tmp_path):
    """`python train.py task=drawer algo=grpo` in full (about 4.5 minutes on 2 CPU cores)."""
    cfg = config.from_overrides(["task=drawer", "algo=grpo", "checkpoint_every=0",
                                 "rollout_log_every=0"])
    rows = loop.run(cfg, tmp_path / "run", progress=False, plot=False)
    assert np.mean([r["success"] for r in rows[-5:]]) >= 0.8
