"""Every reward weight is a config key: it reaches the env's reward, a bad value names the key
and its range, and config.json keeps it."""

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import pytest
import yaml

from sage_jax.algos import config
from sage_jax.algos.trainer import Trainer
from sage_jax.guidance.rewards import REWARD_RANGES, ConceptReward, RewardConfig

CHANGED = {"mode": "sparse", "alpha": 0.5, "w_prog": 1.5, "w_afford": 0.5, "sigma": 0.1,
           "rho": 0.2, "w_p": 2.0, "w_q": 0.3, "progress": "one_sided",
           "shaping": "potential", "lambda_shape": 0.3, "success": "terminal"}


def test_every_reward_key_reaches_the_env_and_config_json():
    overrides = [f"sage.reward.{k}={v}" for k, v in CHANGED.items()]
    cfg = config.from_overrides(["num_envs=8", *overrides])
    assert Trainer(cfg).env.reward.config == RewardConfig(**CHANGED)
    assert config.to_mapping(cfg)["sage"]["reward"] == CHANGED
    assert set(CHANGED) == {f.name for f in dataclasses.fields(RewardConfig)}


def test_the_yaml_reward_section_is_the_papers_defaults():
    path = pathlib.Path(__file__).parents[2] / "sage_jax/configs/config.yaml"
    section = yaml.safe_load(path.read_text())["sage"]["reward"]
    assert section == dataclasses.asdict(RewardConfig())


@pytest.mark.parametrize("key,bad,allowed", [("sigma", 0.0, r"\(0.0, inf\]"),
                                             ("rho", -1.0, r"\(0.0, inf\]"),
                                             ("alpha", 1.5, r"\[0.0, 1.0\]"),
                                             ("w_prog", -0.1, r"\[0.0, inf\]")])
def test_a_bad_weight_names_the_key_and_its_range(key, bad, allowed):
    assert key in REWARD_RANGES
    with pytest.raises(config.ConfigError, match=rf"'sage.reward'.*'{key}' must be in {allowed}"):
        config.from_mapping({"sage": {"reward": {key: bad}}})
    with pytest.raises(config.ConfigError, match=r"sage.reward.sgima"):
        config.from_mapping({"sage": {"reward": {"sgima": 0.1}}})
    with pytest.raises(config.ConfigError, match=r"sage.lambda_kcs .* must be in \[0, inf\)"):
        config.from_mapping({"sage": {"lambda_kcs": -1}})


def test_a_config_json_with_the_reward_mode_alone_still_loads():
    cfg = config.from_mapping({"sage": {"reward": "sparse"}})
    assert cfg.sage.reward == RewardConfig(mode="sparse")


def test_sigma_and_rho_change_the_steps_guidance_terms(env_fns):
    """σ and ρ as set reach φ_prog and φ_afford of a state where the drawer is part-open."""
    env, reset, _ = env_fns("drawer")
    state = jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(0), 4)))
    span = state.info.p_s.joint_range[1] - state.info.p_s.joint_range[0]
    opened = env.with_part_position(state, state.info.q0 + 0.2 * span)

    def terms(**weights):
        changed = ConceptReward(env.blueprint, env.task.goal_sign, RewardConfig(**weights))
        return env.with_reward(changed).reward_terms(opened.data, opened.info)

    base, narrow = terms(), terms(sigma=0.1, rho=0.2)
    # φ_prog = exp(−0.3² / σ): 0.914 at σ = 1, 0.407 at σ = 0.1.
    assert float(base["phi_prog"]) == pytest.approx(float(jnp.exp(-0.09)), rel=1e-4)
    assert float(narrow["phi_prog"]) == pytest.approx(float(jnp.exp(-0.9)), rel=1e-4)
    assert float(narrow["phi_afford"]) < float(base["phi_afford"])
