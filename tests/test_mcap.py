"""MCAP rollout logs: record -> write -> read round trip, Foxglove schemas, clear errors on
damaged files, and the trainer writing them without ever failing because of them."""

import numpy as np
import pytest
from mcap.reader import make_reader

from sage_jax.algos import loop
from sage_jax.io import mcap
from tests.algos.episodes import expert_recording


def _recording():
    return expert_recording("drawer")


def test_recording_holds_every_field_per_step_and_env():
    r = _recording()
    assert r.num_envs == 4
    t, e = r.steps["tcp_pos"].shape[:2]
    assert (t, e) == (99, 4)  # the episode less one step: no autoreset inside
    for name, shape in {"tcp_quat": (4,), "action": (7,), "v_star": (3,), "grasp_pos": (6, 3),
                        "grasp_quat": (6, 4), "p_k": (), "reward": (), "phi_prog": (),
                        "phi_afford": (), "success": (), "p_k_estimated": ()}.items():
        assert r.steps[name].shape == (t, e, *shape), name
    g = len(r.scene.names)
    assert r.steps["geom_pos"].shape == (t, e, g, 3) and r.scene.sizes.shape == (e, g, 3)
    assert "floor" not in r.scene.names and "handle_bar" in r.scene.names
    np.testing.assert_allclose(np.linalg.norm(r.steps["geom_quat"], axis=-1), 1.0, atol=1e-5)


def test_write_then_read_gives_back_every_number(tmp_path):
    r = _recording()
    path = mcap.write(tmp_path / "log.mcap", r)
    back = mcap.read(path)
    for name, value in r.steps.items():
        if name.startswith("geom_"):
            continue
        np.testing.assert_allclose(back[name], value, rtol=1e-6, atol=1e-7, err_msg=name)
    for name, value in r.concept.items():
        if value.dtype.kind in "US":
            assert back[f"concept/{name}"].tolist() == value.tolist()
        else:
            np.testing.assert_allclose(back[f"concept/{name}"], value, rtol=1e-6)
    np.testing.assert_allclose(back["time"][:, 0], np.arange(99) * 0.05)


def test_log_uses_foxglove_scene_and_transform_schemas(tmp_path):
    path = mcap.write(tmp_path / "log.mcap", _recording())
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics["/env0/scene"] == topics["/env1/scene"] == "foxglove.SceneUpdate"
    assert topics["/tf"] == "foxglove.FrameTransforms"
    counts = summary.statistics.channel_message_counts
    by_topic = {summary.channels[c].topic: n for c, n in counts.items()}
    assert by_topic["/env0/scene"] == by_topic["/env3/step"] == 99


def test_a_capsule_becomes_a_cylinder_and_two_spheres_and_a_mesh_a_triangle_list():
    triangle = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]])
    scene = mcap.Scene(names=("bar", "hull"), types=(mcap.CAPSULE, mcap.MESH),
                       rgba=np.ones((2, 4)), sizes=np.array([[[0.01, 0.05, 0], [0, 0, 0]]]),
                       meshes={1: triangle})
    out = mcap._primitives(scene, 0, np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
    assert len(out["cylinders"]) == 1 and len(out["spheres"]) == 2
    assert len(out["triangles"]) == 1 and not out["cubes"]


def test_damaged_or_foreign_files_give_a_clear_error(tmp_path):
    path = mcap.write(tmp_path / "log.mcap", _recording())
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(mcap.McapLogError, match="cut.mcap: truncated or corrupt"):
        mcap.read(cut)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(mcap.McapLogError, match="junk.mcap: truncated or corrupt"):
        mcap.read(junk)
    with pytest.raises(mcap.McapLogError, match="no MCAP log at"):
        mcap.read(tmp_path / "missing.mcap")


def test_a_failing_rollout_log_does_not_stop_training(tmp_path, capsys):
    def broken(keys, params):
        raise OSError("disk full")

    loop.log_rollouts(broken, None, tmp_path / "x.mcap", 2, 0)
    assert "rollout log" in capsys.readouterr().err and not (tmp_path / "x.mcap").exists()
    ok = lambda keys, params: _recording()
    loop.log_rollouts(ok, None, tmp_path / "r" / "y.mcap", 2, 0)
    assert mcap.read(tmp_path / "r" / "y.mcap")["p_k"].shape == (99, 4)
