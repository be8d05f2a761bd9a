"""PartNet-Mobility style import: the same checks as the procedural objects (vmap smoke test,
kinematics against C MuJoCo, v* against finite differences, the expert), hull decomposition and
clear errors."""

import functools
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import trimesh
from mujoco import mjx

from sage_jax import tasks
from sage_jax.algos import demos
from sage_jax.concepts import blueprints as bp
from sage_jax.concepts import transforms as tf
from sage_jax.sim import urdf
from tests.sim import partnet_folders as pf
from tests.sim.rollouts import trajectory

OBJECTS = {"drawer": pf.cabinet_with_drawer, "door": pf.cabinet_with_door}


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, pathlib.Path]:
    root = tmp_path_factory.mktemp("partnet")
    return {name: make(root / name) for name, make in OBJECTS.items()}


@functools.cache
def _env(folder: pathlib.Path):
    env = tasks.make(f"{tasks.URDF_PREFIX}{folder}")  # train.py's task=urdf:<folder>
    return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


@pytest.mark.heavy
@pytest.mark.parametrize("name", OBJECTS)
def test_imported_object_steps_under_vmap_deterministically(folders, name):
    env, reset, step = _env(folders[name])
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (4, 7), minval=-1, maxval=1)

    state, q1 = trajectory(reset, step, keys, actions)
    _, q2 = trajectory(reset, step, keys, actions)
    np.testing.assert_array_equal(q1, q2)
    for k, shape in env.observation_size.items():
        assert state.obs[k].shape == (4, *shape)
    assert np.isfinite(q1).all() and np.isfinite(np.asarray(state.obs["privileged"])).all()
    assert not bool(jnp.any(state.done))
    origins = np.asarray(state.info.p_s.axis_origin)
    assert len({np.round(o, 6).tobytes() for o in origins}) == 4  # each key its own pose


@pytest.mark.parametrize("name", OBJECTS)
def test_imported_kinematics_and_structure_match_c_mujoco(folders, name):
    env, _, _ = _env(folders[name])
    b, scene = env.blueprint, env.scene
    kinematics = jax.jit(lambda f, q: mjx.kinematics(
        f.apply(scene.mjx_model), mjx.make_data(scene.mjx_model).replace(qpos=q)))
    rng = np.random.default_rng(0)
    for seed in range(2):
        params = b.sample(jax.random.PRNGKey(seed))
        layout = b.layout(params)
        mj = mujoco.MjModel.from_xml_string(scene.instance_xml(layout))
        data = mujoco.MjData(mj)
        data.qpos[:] = rng.uniform(mj.jnt_range[:, 0], mj.jnt_range[:, 1])
        mujoco.mj_forward(mj, data)
        d = kinematics(scene.fields(layout), jnp.asarray(data.qpos, jnp.float32))
        for field in ("xpos", "xquat", "geom_xpos", "xanchor", "xaxis"):
            np.testing.assert_allclose(np.asarray(getattr(d, field)), getattr(data, field),
                                       atol=1e-4, err_msg=f"{name} seed {seed}: {field}")
        ps = b.structural_params(params)
        j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, "part_joint")
        mujoco.mj_forward(mj, data)
        np.testing.assert_allclose(ps.axis_origin, data.xanchor[j], atol=1e-5)
        np.testing.assert_allclose(ps.axis_dir, data.xaxis[j], atol=1e-5)
        np.testing.assert_allclose(ps.joint_range, mj.jnt_range[j], atol=1e-6)


@pytest.mark.parametrize("name", OBJECTS)
def test_imported_v_star_is_the_grasp_point_velocity(folders, name):
    env, _, _ = _env(folders[name])
    b, scene = env.blueprint, env.scene
    part = scene.body_ids[scene.layout_names[0].index("part")]
    adr = int(scene.mj_model.jnt_qposadr[scene.joint_ids[0]])

    @jax.jit
    def part_pose(fields, q):
        m = fields.apply(scene.mjx_model)
        d = mjx.kinematics(m, mjx.make_data(m).replace(qpos=jnp.zeros(m.nq).at[adr].set(q)))
        return d.xpos[part], d.xquat[part]

    params = b.sample(jax.random.PRNGKey(3))
    ps, fields = b.structural_params(params), scene.fields(b.layout(params))
    q = 0.3 * ps.joint_range[1]
    grasp = b.grasp_set(params, ps, bp.KinematicParams(q=q)).pos[0]
    pos, quat = part_pose(fields, q)
    local = tf.quat_rotate(tf.quat_conj(quat), grasp - pos)
    world = lambda dq: (lambda x, r: x + tf.quat_rotate(r, local))(*part_pose(fields, q + dq))
    fd = (world(1e-2) - world(-1e-2)) / 2e-2
    np.testing.assert_allclose(fd / jnp.linalg.norm(fd), bp.interaction_direction(ps, grasp),
                               atol=1e-3)


def test_grasps_sit_on_the_handle_bar(folders):
    """The drawer's bar is 1.6 cm thick, its front face 6.3 cm before the drawer's front; the
    grasps are on the bar's axis, pinching it across its thin (vertical) side."""
    env, _, _ = _env(folders["drawer"])
    b = env.blueprint
    params = b.sample(jax.random.PRNGKey(0))
    ps = b.structural_params(params)
    grasps = b.grasp_set(params, ps, bp.KinematicParams(q=jnp.float32(0.0)))
    obj = b.object_pose(params)
    local = jax.vmap(lambda p: tf.quat_rotate(tf.quat_conj(obj.quat), p - obj.pos))(grasps.pos)
    np.testing.assert_allclose(local[:, 0], urdf.GRASP_INSET, atol=1e-5)  # bar axis
    np.testing.assert_allclose(local[:, 2], 0.15, atol=1e-5)  # the bar's height
    assert float(jnp.max(jnp.abs(local[:, 1]))) < 0.06  # along the 12 cm bar
    fingers = jax.vmap(lambda q: tf.quat_to_mat(tf.quat_mul(tf.quat_conj(obj.quat), q)))(
        grasps.quat)[:, :, 2]
    np.testing.assert_allclose(jnp.abs(fingers[:, 2]), 1.0, atol=1e-5)


@pytest.mark.heavy
@pytest.mark.parametrize("name", OBJECTS)
def test_expert_opens_imported_objects(folders, name):
    env, _, _ = _env(folders[name])
    rate = demos.expert_success_rate(env, jax.random.split(jax.random.PRNGKey(5), 8))
    assert float(rate) >= 7 / 8


def test_touching_is_restricted_to_the_part_front(folders):
    env, _, _ = _env(folders["drawer"])
    mj = env.mj_model
    touch = {mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(mj.ngeom)
             if mj.geom_conaffinity[g] & 2}
    assert touch and all(n.startswith(("part_", "handle_")) for n in touch)
    carcass = [g for g in range(mj.ngeom)
               if (mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith("carcass")]
    assert carcass and not any(mj.geom_conaffinity[g] or mj.geom_contype[g] for g in carcass)


# ---- hulls ------------------------------------------------------------------------------------
def _inside_hull(hull: np.ndarray, points: np.ndarray, tol: float) -> np.ndarray:
    h = trimesh.convex.convex_hull(hull)
    offsets = np.einsum("fk,fk->f", h.face_normals, h.triangles[:, 0, :])
    return (points @ h.face_normals.T <= offsets + tol).all(axis=1)


def test_a_concave_piece_is_cut_into_hulls_that_cover_it_tightly():
    piece = pf.concave_piece()
    hulls = urdf.convex_pieces(piece, urdf.ImportOptions())
    assert len(hulls) >= 2
    covered = np.zeros(len(piece.vertices), bool)
    for h in hulls:
        covered |= _inside_hull(h, piece.vertices, 1e-6)
    assert covered.all()
    total = sum(trimesh.convex.convex_hull(h).volume for h in hulls)
    assert total < 1.5 * piece.volume < piece.convex_hull.volume  # one hull would be 3x


def test_separate_pieces_get_a_hull_each_and_vertices_are_capped():
    boxes = trimesh.util.concatenate([trimesh.creation.box((0.1, 0.1, 0.1)),
                                      trimesh.creation.box((0.1, 0.1, 0.1)).apply_translation(
                                          (0.5, 0, 0))])
    assert len(urdf.convex_pieces(boxes, urdf.ImportOptions())) == 2
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    (hull,) = urdf.convex_pieces(sphere, urdf.ImportOptions(max_hull_vertices=20))
    assert len(hull) == 20


# ---- errors -----------------------------------------------------------------------------------
def _copy(folders, tmp_path, name="drawer") -> pathlib.Path:
    import shutil
    return pathlib.Path(shutil.copytree(folders[name], tmp_path / name))


def _edit(path: pathlib.Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_a_urdf_task_names_a_folder_train_py_can_reach(folders, tmp_path):
    env = tasks.make(f"urdf:{folders['drawer']}", reward={"sigma": 0.1}, episode_steps=7)
    assert env.blueprint.name == urdf.load(folders["drawer"]).name
    assert (env.reward.config.sigma, env.config.episode_steps) == (0.1, 7)
    with pytest.raises(urdf.UrdfError, match="not a folder: .*missing"):
        tasks.make(f"urdf:{tmp_path / 'missing'}")


def test_a_scanned_mesh_with_degenerate_faces_and_a_flat_tilted_piece_imports(folders,
                                                                              tmp_path):
    folder = _copy(folders, tmp_path)
    path = folder / "textured_objs" / "drawer_front.obj"
    front = trimesh.load(path, force="mesh", process=False)
    n = len(front.vertices)
    flat = np.array([[-0.03, -0.1, 0.0], [-0.03, 0.1, 0.02], [-0.02, 0.1, 0.12],
                     [-0.02, -0.1, 0.10]])  # a quad in a tilted plane: zero thickness
    vertices = np.concatenate([front.vertices, front.vertices[:1], flat])
    faces = np.concatenate([front.faces, [[0, 0, 1]],  # a zero-area face
                            [[n + 1, n + 2, n + 3], [n + 1, n + 3, n + 4]]])
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    env = tasks.make_urdf(str(folder))
    assert len(env.blueprint.hull_sources) > len(urdf.load(folders["drawer"]).hull_sources)


def test_missing_mesh_names_the_urdf_line_and_the_file(folders, tmp_path):
    folder = _copy(folders, tmp_path)
    (folder / "textured_objs" / "drawer_handle.obj").unlink()
    with pytest.raises(urdf.UrdfError, match=r"mobility.urdf:\d+: mesh file not found: .*"
                                             r"drawer_handle.obj"):
        urdf.load(folder)


def test_unknown_joint_type_names_the_joint_and_line(folders, tmp_path):
    folder = _copy(folders, tmp_path)
    _edit(folder / "mobility.urdf", 'type="prismatic"', 'type="planar"')
    with pytest.raises(urdf.UrdfError, match=r"mobility.urdf:6: joint 'joint_0' has type "
                                             r"'planar'; allowed: prismatic"):
        urdf.load(folder)


def test_malformed_urdf_names_the_line(folders, tmp_path):
    folder = _copy(folders, tmp_path)
    _edit(folder / "mobility.urdf", "</joint>\n  <joint", "</joint\n  <joint")
    with pytest.raises(urdf.UrdfError, match=r"mobility.urdf:\d+: malformed XML"):
        urdf.load(folder)


def test_bad_semantics_are_named(folders, tmp_path):
    folder = _copy(folders, tmp_path)
    (folder / "semantics.txt").write_text("link_0 slider\n")
    with pytest.raises(urdf.UrdfError, match=r"semantics.txt:1: expected '<link> <joint word>"):
        urdf.load(folder)
    (folder / "semantics.txt").write_text("link_7 slider drawer\n")
    with pytest.raises(urdf.UrdfError, match=r"links \['link_7'\] are not in"):
        urdf.load(folder)
    (folder / "semantics.txt").write_text("link_0 static drawer\n")
    with pytest.raises(urdf.UrdfError, match="no link with a 'slider' or 'hinge' joint"):
        urdf.load(folder)
    (folder / "semantics.txt").write_text("link_0 hinge drawer\n")
    with pytest.raises(urdf.UrdfError, match="is a hinge but its joint 'joint_0' is prismatic"):
        urdf.load(folder)


def test_missing_folder_or_file_is_named(folders, tmp_path):
    with pytest.raises(urdf.UrdfError, match="not a folder"):
        urdf.load(tmp_path / "nowhere")
    folder = _copy(folders, tmp_path)
    (folder / "semantics.txt").unlink()
    with pytest.raises(urdf.UrdfError, match="missing file: .*semantics.txt"):
        urdf.load(folder)
