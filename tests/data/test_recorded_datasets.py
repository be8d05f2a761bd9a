"""Datasets on disk: a bit-exact round trip, refusals that name the file, batches that visit
every transition once per pass, and (heavy) a recorded episode whose concept arrays give back
the rewards logged while it was recorded."""

import json

import jax
import numpy as np
import pytest

from sage_jax.data import record
from sage_jax.io import dataset


def _shards(n_shards=3, rollouts=2, steps=5, seed=0):
    rng = np.random.default_rng(seed)
    return [{"obs/proprio": rng.normal(size=(rollouts, steps, 4)).astype(np.float32),
             "action": rng.uniform(-1, 1, (rollouts, steps, 7)).astype(np.float32),
             "done": rng.uniform(size=(rollouts, steps)) < 0.2,
             "metric/step": np.arange(i * rollouts * steps, (i + 1) * rollouts * steps,
                                      dtype=np.int32).reshape(rollouts, steps)}
            for i in range(n_shards)]


def test_a_dataset_round_trips_bit_exactly(tmp_path):
    shards = _shards()
    out = dataset.write(tmp_path / "d", shards, {"task": "drawer", "policy": "expert"})
    data = dataset.Dataset(out)
    assert data.meta["task"] == "drawer" and data.meta["rollouts"] == 6 and len(data) == 30
    assert data.meta["arrays"]["action"] == [[7], "<f4"]
    for i, expected in enumerate(shards):
        got = data.shard(i)
        assert set(got) == set(expected)
        for k in expected:
            assert got[k].dtype == expected[k].dtype
            np.testing.assert_array_equal(got[k], expected[k])
    flat = data.transitions()
    np.testing.assert_array_equal(flat["metric/step"], np.arange(30))
    with pytest.raises(dataset.DatasetError, match="exists"):
        dataset.write(out, shards, {})


def test_batches_visit_every_transition_once_per_pass(tmp_path):
    data = dataset.Dataset(dataset.write(tmp_path / "d", _shards(), {}))
    batches = data.batches(batch_size=4, seed=1)
    seen = np.concatenate([next(batches)["metric/step"] for _ in range(15)])  # 2 passes of 30
    assert sorted(seen[:28].tolist()) != list(range(28))  # shuffled
    np.testing.assert_array_equal(np.bincount(seen, minlength=30), np.full(30, 2))


@pytest.mark.parametrize("damage", ["truncate", "flip", "delete", "no_meta", "format"])
def test_a_damaged_dataset_is_refused_naming_the_file(tmp_path, damage):
    out = dataset.write(tmp_path / "d", _shards(), {})
    shard = out / dataset.shard_name(1)
    if damage == "truncate":
        shard.write_bytes(shard.read_bytes()[:100])
    elif damage == "flip":
        raw = bytearray(shard.read_bytes())
        raw[-200] ^= 0xFF
        shard.write_bytes(bytes(raw))
    elif damage == "delete":
        shard.unlink()
    elif damage == "no_meta":
        (out / dataset.META).unlink()
    else:
        meta = json.loads((out / dataset.META).read_text())
        (out / dataset.META).write_text(json.dumps({**meta, "format": "other/9"}))
    named = dataset.META if damage in ("no_meta", "format") else shard.name
    with pytest.raises(dataset.DatasetError, match=named):
        dataset.Dataset(out)


def test_the_command_refuses_bad_arguments_by_name():
    with pytest.raises(SystemExit, match="allowed keys"):
        record.parse(["out=x", "episode=3"])
    with pytest.raises(SystemExit, match="policy 'scripted'"):
        record.parse(["out=x", "policy=scripted"])
    with pytest.raises(SystemExit, match="noise must be a number >= 0"):
        record.parse(["out=x", "noise=-1"])
    with pytest.raises(SystemExit, match="episodes must be a whole number >= 1"):
        record.parse(["out=x", "episodes=0"])
    with pytest.raises(SystemExit, match="out=<folder> is required"):
        record.parse([])


@pytest.mark.heavy
def test_recorded_episodes_hold_what_the_reward_was_computed_from(tmp_path):
    """Three noisy expert episodes of a short drawer episode, two per shard: shapes, the
    observation chain, and φ_prog, φ_afford, R_AC and r_t (`rewards.recorded_terms`) recomputed
    from the concept arrays equal the logged terms."""
    from sage_jax import tasks
    from sage_jax.algos import demos
    from sage_jax.guidance import rewards

    env = tasks.make("drawer", episode_steps=12)
    policy = record.noisy(demos.expert_policy(demos.ScriptedExpert(env)), 0.1)
    out = record.record(env, policy, None, tmp_path / "d", episodes=3, num_envs=2, seed=0,
                        meta={"policy": "expert", "noise": 0.1})
    data = dataset.Dataset(out)
    assert [s["rollouts"] for s in data.meta["shards"]] == [2, 1]
    assert data.meta["env"]["episode_steps"] == 12 and data.meta["steps_per_rollout"] == 12
    r = data.rollouts()
    assert r["action"].shape == (3, 12, 7) and r["obs/proprio"].shape[:2] == (3, 12)
    assert np.all(np.abs(r["action"]) <= 1)
    assert r["done"][:, -1].all() and not r["done"][:, :-1].any()
    np.testing.assert_array_equal(r["next_obs/proprio"][:, :-1], r["obs/proprio"][:, 1:])
    np.testing.assert_array_equal(r["reward"], r["metric/reward"])
    c = {k.split("/", 1)[1]: v for k, v in r.items() if k.startswith("concept/")}
    cfg = env.reward.config
    dpk = (c["q"] - c["q0"]) / (c["joint_range"][..., 1] - c["joint_range"][..., 0])
    prog = jax.vmap(rewards.phi_prog, (0, None, None))(dpk.reshape(-1), 0.5, cfg.sigma)
    afford = jax.vmap(lambda p, q, gp, gq: rewards.phi_afford(p, q, gp, gq, cfg.rho, cfg.w_p,
                                                              cfg.w_q))(
        *(c[k].reshape(-1, *c[k].shape[2:]) for k in ("tcp_pos", "tcp_quat", "grasp_pos",
                                                       "grasp_quat")))
    np.testing.assert_allclose(prog, r["metric/phi_prog"].reshape(-1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(afford, r["metric/phi_afford"].reshape(-1), rtol=1e-5,
                               atol=1e-6)
    np.testing.assert_allclose(rewards.concept_reward(prog, afford, cfg.w_prog, cfg.w_afford),
                               r["metric/r_ac"].reshape(-1), rtol=1e-5, atol=1e-6)
    # The library's recomputation of r_t from what was recorded, as an offline algorithm runs it.
    flat = lambda k: r[k].reshape(-1, *r[k].shape[2:])  # noqa: E731
    terms = jax.vmap(lambda c, s, e, f: rewards.recorded_terms(cfg, env.task.goal_sign, c, s, e,
                                                                f))(
        {k: flat(f"concept/{k}") for k in c}, flat("metric/success"),
        flat("metric/episode_success"), flat("done"))
    np.testing.assert_allclose(terms["reward"], r["metric/reward"].reshape(-1), rtol=1e-5,
                               atol=1e-6)
