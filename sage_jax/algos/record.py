"""Record a policy's rollouts on a few envs for the MCAP log: one jitted scan that keeps, per
control step, the TCP pose, the action, every reward term, P_k^t, v*_t, the grasp set and the
geoms' poses."""

from __future__ import annotations

from collections.abc import Callable

import jax
import mujoco
import numpy as np
from mujoco import mjx

from sage_jax.algos import rollout
from sage_jax.algos.rollout import GuideFn, Policy, kcs_targets
from sage_jax.concepts import transforms as tf
from sage_jax.io import mcap, video
from sage_jax.sim.env import ArticulationEnv, State
from sage_jax.sim.staged import StagedEnv

_TYPES = {mujoco.mjtGeom.mjGEOM_BOX: mcap.BOX, mujoco.mjtGeom.mjGEOM_SPHERE: mcap.SPHERE,
          mujoco.mjtGeom.mjGEOM_CAPSULE: mcap.CAPSULE, mujoco.mjtGeom.mjGEOM_MESH: mcap.MESH}


def drawn_geoms(env: ArticulationEnv) -> np.ndarray:
    """Ids of the geoms a log draws: every box, sphere, capsule and mesh (not the floor)."""
    return np.flatnonzero(np.isin(env.mj_model.geom_type, list(_TYPES)))


def _step_record(env: ArticulationEnv, action: jax.Array, post: State, geoms: np.ndarray
                 ) -> dict[str, jax.Array]:
    """What the log keeps of one env's step: the action and the post-step state it led to."""
    data, info = post.data, post.info
    tcp_pos, tcp_quat = env.tcp_pose(data)
    grasps = env.grasp_set(data, info)
    model = info.fields.apply(env.mjx_model)
    kin = mjx.kinematics(model, data)
    tracked = {"p_k_estimated": info.guide.q} if "tracking_error" in post.metrics else {}
    p_k = (env.stage_values(env.view(data, info), info.stage)["progress"]
           if isinstance(env, StagedEnv) else env.kinematic_params(data, info).q)
    return {
        "tcp_pos": tcp_pos, "tcp_quat": tcp_quat, "action": action,
        "p_k": p_k, "qpos": data.qpos,
        "grasp_pos": grasps.pos, "grasp_quat": grasps.quat,
        **post.metrics, **tracked,
        "geom_pos": kin.geom_xpos[geoms],
        "geom_quat": jax.vmap(tf.mat_to_quat)(kin.geom_xmat[geoms].reshape(-1, 3, 3)),
    }


def recorder(env: ArticulationEnv, policy: Policy, num_steps: int | None = None,
             guide: GuideFn | None = None) -> Callable[..., mcap.Recording]:
    """`record(keys, params=None) -> Recording` of `policy` from fresh resets, one env per key,
    for `num_steps` control steps (default: the episode less one step, so no autoreset happens
    in the record); with `guide`, each state is guided by the concept expert (its P_k^t
    estimate is logged as `p_k_estimated`). Build once and call as often as needed (params are
    an argument, so new params do not recompile)."""
    num_steps = num_steps or env.config.episode_steps - 1
    geoms = drawn_geoms(env)

    def record_step(state: State, action: jax.Array, post: State) -> dict[str, jax.Array]:
        v_star, holding = kcs_targets(env, post)
        row = jax.vmap(lambda a, s: _step_record(env, a, s, geoms))(action, post)
        return {**row, "v_star": v_star, "holding": holding}

    @jax.jit
    def run(keys, params):
        state = rollout.start(env, keys, params, guide)
        _, steps, _ = rollout.run(env, policy, params, state, keys[0], num_steps, guide,
                                  record_step)
        return steps.record, state.info, state.info.fields.geom_size[:, geoms]

    mj = env.mj_model
    meshes = {}
    for i, g in enumerate(geoms):
        if mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            m = mj.geom_dataid[g]
            verts = mj.mesh_vert[mj.mesh_vertadr[m]:mj.mesh_vertadr[m] + mj.mesh_vertnum[m]]
            faces = mj.mesh_face[mj.mesh_faceadr[m]:mj.mesh_faceadr[m] + mj.mesh_facenum[m]]
            meshes[i] = verts[faces]
    names = tuple(mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom{g}"
                  for g in geoms)
    types = tuple(_TYPES[mujoco.mjtGeom(int(mj.geom_type[g]))] for g in geoms)

    def record(keys: jax.Array, params=None) -> mcap.Recording:
        steps, info, sizes = jax.device_get(run(keys, params))
        concept = _concept(env, info)
        scene = mcap.Scene(names=names, types=types, rgba=mj.geom_rgba[geoms].copy(),
                           sizes=np.asarray(sizes), meshes=meshes)
        return mcap.Recording(control_dt=env.config.control_dt,
                              steps={k: np.asarray(v) for k, v in steps.items()},
                              concept={k: np.asarray(v) for k, v in concept.items()},
                              scene=scene)

    return record


def _concept(env, info) -> dict[str, np.ndarray]:
    """What a log keeps of each episode's concept: the target part's P_s and instruction, or,
    on a staged task, where its objects stood and the instruction; {name: [B, ...]}."""
    if isinstance(env, StagedEnv):
        return {"object_start": info.start,
                "instruction": np.asarray(env.task.instructions * len(info.start))}
    p_s = info.p_s
    return {"axis_origin": p_s.axis_origin, "axis_dir": p_s.axis_dir,
            "joint_range": p_s.joint_range, "revolute": p_s.revolute,
            "part_pos": p_s.part_pos, "part_quat": p_s.part_quat,
            "part_extents": p_s.part_extents, "target": info.target,
            "instruction": np.asarray(env.task.instructions)[info.target]}


def write_video(env: ArticulationEnv, keys: jax.Array, recording: mcap.Recording,
                path, width: int = 160, height: int = 120):
    """A GIF of a recording (made from `keys`) with the envs side by side, each drawn from its
    own instance's MJCF (io/video.py says which OpenGL backend it needs); returns the path."""
    info = jax.device_get(jax.vmap(env.reset)(keys).info)
    models = [mujoco.MjModel.from_xml_string(env.scene.instance_xml(env.episode_layout(
        jax.tree.map(lambda x, e=e: x[e], info)))) for e in range(len(keys))]
    frames = video.render(models, recording.steps["qpos"], width, height)
    return video.write_gif(path, frames, 1.0 / env.config.control_dt)
