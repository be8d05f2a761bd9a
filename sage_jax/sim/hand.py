"""The floating parallel-jaw gripper of a compiled scene (mjcf/gripper.xml): its joint ids,
the actuator targets of a 7-D action, the TCP pose, the finger opening and the hand part of
the observation. Every env shares it; every function is for one instance."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sage_jax.concepts import transforms as tf

HAND_JOINTS = ("hand_x", "hand_y", "hand_z", "hand_yaw", "hand_pitch", "hand_roll")
FINGER_JOINTS = ("finger_left", "finger_right")
# The action's last entry g: `binary` shuts the fingers for g > 0 and opens them fully
# otherwise; `position` sets each finger's target to (1 − g)/2 of its stroke.
GRIPPERS = ("binary", "position")
# Fingers targeted below this fraction of their stroke are commanded shut: a binary target is
# 0 or 1, and a position target this narrow (11 mm a finger) squeezes every handle.
SHUT_FRACTION = 0.25


def _wrap_angle(x: jax.Array) -> jax.Array:
    return jnp.mod(x + jnp.pi, 2 * jnp.pi) - jnp.pi


class Hand:
    """The gripper's joints in `mj` (names resolved once), its control limits (`max_delta_pos`
    m and `max_delta_rot` rad per control step at a full action) and how the action sets the
    fingers (`gripper`, one of GRIPPERS, checked by EnvConfig)."""

    def __init__(self, mj: mujoco.MjModel, max_delta_pos: float, max_delta_rot: float,
                 gripper: str = "binary"):
        jid = lambda n: mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)
        self.max_delta_pos, self.max_delta_rot = max_delta_pos, max_delta_rot
        self.gripper = gripper
        self.qadr = np.array([mj.jnt_qposadr[jid(n)] for n in HAND_JOINTS])
        self.vadr = np.array([mj.jnt_dofadr[jid(n)] for n in HAND_JOINTS])
        self.finger_qadr = np.array([mj.jnt_qposadr[jid(n)] for n in FINGER_JOINTS])
        self.lo = mj.jnt_range[[jid(n) for n in HAND_JOINTS], 0].astype(np.float32)
        self.hi = mj.jnt_range[[jid(n) for n in HAND_JOINTS], 1].astype(np.float32)
        self.finger_open = float(mj.jnt_range[jid("finger_left"), 1])
        hand = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "hand")
        site = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        # The hinges pivot about the TCP, so TCP = home + slide joint values.
        self.tcp_home = (mj.body_pos[hand] + mj.site_pos[site]).astype(np.float32)
        self.ctrl_home = np.zeros(mj.nu, np.float32)
        self.ctrl_home[-2:] = self.finger_open

    def start(self, qpos: jax.Array, jitter: jax.Array) -> tuple[jax.Array, jax.Array]:
        """qpos [nq] with the hand at home + `jitter` [3] and the fingers open; its ctrl [nu]."""
        qpos = qpos.at[self.qadr[:3]].set(jitter).at[self.finger_qadr].set(self.finger_open)
        return qpos, jnp.asarray(self.ctrl_home).at[:3].set(jitter)

    def control(self, qpos: jax.Array, action: jax.Array) -> jax.Array:
        """Actuator targets [nu] from a 7-D action and the current joint positions."""
        a = jnp.clip(jnp.nan_to_num(action, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)
        hand = qpos[self.qadr]
        pos = hand[:3] + self.max_delta_pos * a[:3]
        rot = tf.quat_to_mat(tf.axis_angle_to_quat(self.max_delta_rot * a[3:6]))
        euler = tf.mat_to_euler_zyx(rot @ tf.euler_zyx_to_mat(hand[3], hand[4], hand[5]))
        euler = hand[3:] + _wrap_angle(euler - hand[3:])  # the nearest equivalent angles
        target = jnp.clip(jnp.concatenate([pos, euler]), self.lo, self.hi)
        finger = self.finger_target(a[6])
        return jnp.concatenate([target, jnp.stack([finger, finger])])

    def finger_target(self, g: jax.Array) -> jax.Array:
        """Each finger's position target (m) from the action's gripper entry g in [-1, 1]; []."""
        if self.gripper == "position":
            return self.finger_open * 0.5 * (1.0 - g)
        return jnp.where(g > 0.0, 0.0, self.finger_open)

    def command(self, opening: jax.Array | float) -> jax.Array:
        """The gripper entry g that targets `opening` (a fraction of the stroke, 1 open); [].
        The binary gripper has two: shut below SHUT_FRACTION, else fully open."""
        opening = jnp.asarray(opening, jnp.float32)
        if self.gripper == "position":
            return 1.0 - 2.0 * jnp.clip(opening, 0.0, 1.0)
        return jnp.where(opening < SHUT_FRACTION, 1.0, -1.0)

    def tcp_pose(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """TCP position [3] and orientation quaternion [4], from the joint positions."""
        hand = data.qpos[self.qadr]
        return (jnp.asarray(self.tcp_home) + hand[:3],
                tf.euler_zyx_to_quat(hand[3], hand[4], hand[5]))

    def opening(self, data: mjx.Data) -> jax.Array:
        """Finger opening as a fraction of the stroke (1 open, 0 shut); []."""
        return jnp.mean(data.qpos[self.finger_qadr]) / self.finger_open

    def closing(self, data: mjx.Data) -> jax.Array:
        """Whether the fingers are commanded shut (targeted below SHUT_FRACTION); []."""
        return data.ctrl[-1] < SHUT_FRACTION * self.finger_open

    def near(self, grasp_pos: jax.Array, data: mjx.Data, distance: float) -> jax.Array:
        """Whether the TCP is within `distance` of one of the grasp positions [K, 3]; []."""
        tcp_pos, _ = self.tcp_pose(data)
        return jnp.min(jnp.sum((grasp_pos - tcp_pos) ** 2, axis=-1)) < distance ** 2

    def proprio(self, data: mjx.Data, elapsed: jax.Array) -> jax.Array:
        """TCP position, TCP rotation (first two columns), finger opening, TCP velocity and the
        elapsed fraction of the episode `elapsed` []; [14]."""
        tcp_pos, tcp_quat = self.tcp_pose(data)
        rot = tf.quat_to_mat(tcp_quat)
        vel = data.qvel[self.vadr[:3]]
        return jnp.concatenate([tcp_pos, rot[:, :2].T.reshape(-1), self.opening(data)[None],
                                vel, elapsed[None]])
