"""The batched model fields written from blueprint parameters give the same kinematics in MJX
as C MuJoCo on the MJCF compiled for that one instance."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sage_jax.concepts import library
from sage_jax.sim import mjcf

CONCEPTS = sorted(library.CONCEPTS)


def _random_qpos(mj: mujoco.MjModel, rng: np.random.Generator) -> np.ndarray:
    lo, hi = mj.jnt_range[:, 0], mj.jnt_range[:, 1]
    return rng.uniform(lo, hi).astype(np.float64)  # one dof per joint in these models


@pytest.mark.parametrize("concept", CONCEPTS)
def test_mjx_kinematics_match_c_mujoco(concept):
    blueprint = library.get(concept)
    scene = mjcf.build(blueprint)
    rng = np.random.default_rng(0)
    kinematics = jax.jit(lambda f, q: mjx.kinematics(
        f.apply(scene.mjx_model), mjx.make_data(scene.mjx_model).replace(qpos=q)))
    for seed in range(3):
        params = blueprint.sample(jax.random.PRNGKey(seed))
        layout = blueprint.layout(params)
        mj = mujoco.MjModel.from_xml_string(scene.instance_xml(layout))
        assert mj.nq == mj.njnt == scene.mj_model.nq
        data = mujoco.MjData(mj)
        data.qpos[:] = _random_qpos(mj, rng)
        mujoco.mj_forward(mj, data)
        d = kinematics(scene.fields(layout), jnp.asarray(data.qpos, jnp.float32))
        for name in ("xpos", "xquat", "geom_xpos", "geom_xmat", "site_xpos", "xanchor",
                     "xaxis"):
            ours = np.asarray(getattr(d, name)).reshape(getattr(data, name).shape)
            np.testing.assert_allclose(ours, getattr(data, name), atol=1e-4,
                                       err_msg=f"{concept} seed {seed}: {name}")
        # Sizes and joint ranges are the instance's.
        np.testing.assert_allclose(scene.fields(layout).geom_size, mj.geom_size, atol=1e-6)
        np.testing.assert_allclose(scene.fields(layout).jnt_range, mj.jnt_range, atol=1e-6)


@pytest.mark.parametrize("concept", CONCEPTS)
def test_structural_params_match_the_compiled_joint(concept):
    """P_s (axis origin and direction in the world) equals MuJoCo's joint anchor and axis."""
    blueprint = library.get(concept)
    scene = mjcf.build(blueprint)
    params = blueprint.sample(jax.random.PRNGKey(7))
    ps = blueprint.structural_params(params)
    mj = mujoco.MjModel.from_xml_string(scene.instance_xml(blueprint.layout(params)))
    data = mujoco.MjData(mj)
    mujoco.mj_forward(mj, data)
    j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT,
                          blueprint.joint_names[int(blueprint.target(params))])
    np.testing.assert_allclose(ps.axis_origin, data.xanchor[j], atol=1e-5)
    np.testing.assert_allclose(ps.axis_dir, data.xaxis[j], atol=1e-5)
    np.testing.assert_allclose(ps.joint_range, mj.jnt_range[j], atol=1e-6)


def test_missing_template_is_named(tmp_path, monkeypatch):
    monkeypatch.setattr(mjcf, "MJCF_DIR", tmp_path)
    with pytest.raises(mjcf.MJCFError, match="scene.xml"):
        mjcf.compose("prismatic_drawer")
