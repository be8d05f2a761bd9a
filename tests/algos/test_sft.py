"""SFT warm-up: the expert-share schedule, the loss on a hand-made batch, the β-mixture of
expert and student, imitation that learns, and (--runslow) the default command's target."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sage_jax.algos import demos, sft
from sage_jax.algos.trainer import TrainConfig, Trainer
from sage_jax.nn.distributions import DiagNormal


def test_expert_share_decays_linearly_then_stays_zero():
    cfg = sft.SFTConfig(iterations=10, expert_fraction=0.5)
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


def test_collect_with_beta_one_replays_the_expert(env_fns):
    env, reset, _ = env_fns("drawer")
    cfg = TrainConfig(algo="ppo", num_envs=4, total_steps=400)
    trainer = Trainer(cfg)
    params = trainer._init_params(jax.random.PRNGKey(0))
    keys = jax.random.split(jax.random.PRNGKey(3), 4)

    @functools.partial(jax.jit, static_argnums=1)
    def run(beta, expert_envs=0):
        return sft.collect(env, trainer.expert, trainer.apply, params, reset(keys),
                           jax.random.PRNGKey(1), env.config.episode_steps, beta, 0.0, 0.99,
                           expert_envs=expert_envs)

    _, with_expert = run(jnp.float32(1.0))
    _, expert_metrics = demos.run_expert(env, keys)
    np.testing.assert_allclose(with_expert.metrics["reward"], expert_metrics["reward"],
                               atol=1e-5)
    assert np.all(np.asarray(with_expert.metrics["episode_success"][-1]) == 1.0)
    # The value target is the discounted return-to-go.
    r = np.asarray(with_expert.reward[:, 0])
    assert float(with_expert.target[-2, 0]) == pytest.approx(r[-2] + 0.99 * r[-1], rel=1e-5)
    # β = 0: the untrained student acts (it does not open the drawer) except in the first two
    # envs, which the expert drives alone; labels stay the expert's.
    _, with_student = run(jnp.float32(0.0), 2)
    np.testing.assert_allclose(with_student.metrics["reward"][:, :2],
                               expert_metrics["reward"][:, :2], atol=1e-5)
    np.testing.assert_array_equal(with_student.metrics["episode_success"][-1], [1, 1, 0, 0])
    label = jax.vmap(trainer.expert.act)(reset(keys))
    np.testing.assert_allclose(with_student.label[0], label, atol=1e-6)


def test_student_mean_action_is_executed_without_noise(env_fns):
    """β = 0 with `student_mean`: two rollout keys give the same trajectory (the student's
    mean); sampling gives two different ones."""
    env, reset, _ = env_fns("drawer")
    trainer = Trainer(TrainConfig(algo="ppo", num_envs=2, total_steps=200))
    params = trainer._init_params(jax.random.PRNGKey(0))
    state = reset(jax.random.split(jax.random.PRNGKey(3), 2))

    @functools.partial(jax.jit, static_argnums=1)
    def proprio(key, student_mean):
        _, demo = sft.collect(env, trainer.expert, trainer.apply, params, state, key, 5,
                              jnp.float32(0.0), 0.1, 0.99, student_mean=student_mean)
        return demo.obs["proprio"]

    keys = jax.random.split(jax.random.PRNGKey(1))
    np.testing.assert_allclose(proprio(keys[0], True), proprio(keys[1], True), atol=1e-6)
    assert not np.allclose(proprio(keys[0], False), proprio(keys[1], False), atol=1e-4)


def test_warmup_success_counts_only_the_envs_the_student_may_drive():
    """With `expert_envs`, the warm-up's success is that of the mixture's envs: at β = 0 the
    untrained student's (0 of 2 episodes), not raised by the expert's two."""
    cfg = TrainConfig(algo="ppo", num_envs=4, total_steps=4 * 100 * 2,
                      sft=sft.SFTConfig(iterations=2, epochs=1, minibatches=1, expert_noise=0.0,
                                        expert_envs=0.5))
    trainer = Trainer(cfg)
    assert trainer.sft_expert_envs == 2
    runner = trainer.init(jax.random.PRNGKey(0)).replace(iteration=jnp.int32(2))  # β = 0
    _, metrics = jax.jit(trainer.sft_iteration)(runner)
    assert float(metrics["sft_beta"]) == 0.0
    assert float(metrics["episodes"]) == 2.0
    assert float(metrics["success"]) == 0.0


def test_imitation_learns_to_open_drawers():
    """The default warm-up (B = 64, 40 iterations): a broken loss, update, label or
    observation leaves the student's mean action far below this."""
    cfg = TrainConfig(algo="grpo", num_envs=64, total_steps=64 * 100 * 40)
    trainer = Trainer(cfg)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    step = jax.jit(trainer.sft_iteration)
    for _ in range(trainer.sft_iterations):
        runner, _ = step(runner)
    mean_policy = lambda state, key: trainer.apply(runner.params, state.obs)[0].mean
    keys = jax.random.split(jax.random.PRNGKey(99), 32)
    _, m = demos.episode_rollout(trainer.env, mean_policy)(keys)
    assert float(np.mean(m["episode_success"][-1])) >= 0.5


@pytest.mark.slow
def test_default_command_reaches_80_percent(tmp_path):
    """`python train.py task=drawer algo=grpo` in full (about 10 minutes on 2 CPU cores)."""
    from benchmarks.learning import resolved_config
    from sage_jax.algos import loop

    resolved = resolved_config(["task=drawer", "algo=grpo"])
    rows = loop.run(loop.train_config(resolved), tmp_path / "run", resolved, progress=False,
                    checkpoint_every=None, plot=False)
    assert np.mean([r["success"] for r in rows[-5:]]) >= 0.8
