"""Rigid-transform helpers in JAX: quaternions are (w, x, y, z), rotations act on column vectors."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    """Hamilton product a ⊗ b; [4], [4] -> [4]."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return jnp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_conj(q: jax.Array) -> jax.Array:
    """Conjugate (the inverse of a unit quaternion); [4] -> [4]."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate vector v by unit quaternion q; [4], [3] -> [3]."""
    return quat_to_mat(q) @ v


def quat_to_mat(q: jax.Array) -> jax.Array:
    """Rotation matrix of a unit quaternion; [4] -> [3, 3]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_quat(r: jax.Array) -> jax.Array:
    """Unit quaternion (w >= 0) of a rotation matrix, branch-free for jit; [3, 3] -> [4]."""
    # Four candidate solutions; take the numerically largest (Shepperd's method).
    t = jnp.trace(r)
    cands = jnp.stack([
        jnp.array([1 + t, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]),
        jnp.array([r[2, 1] - r[1, 2], 1 + 2 * r[0, 0] - t, r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]]),
        jnp.array([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1 + 2 * r[1, 1] - t, r[1, 2] + r[2, 1]]),
        jnp.array([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1 + 2 * r[2, 2] - t]),
    ])
    diag = jnp.array([1 + t, 1 + 2 * r[0, 0] - t, 1 + 2 * r[1, 1] - t, 1 + 2 * r[2, 2] - t])
    q = cands[jnp.argmax(diag)]
    q = q / jnp.linalg.norm(q)
    return q * jnp.where(q[0] < 0, -1.0, 1.0)


def axis_angle_to_quat(v: jax.Array) -> jax.Array:
    """Quaternion of the rotation by |v| about v/|v| (finite at v = 0); [3] -> [4]."""
    angle_sq = jnp.sum(v * v)
    safe = angle_sq > 1e-12
    angle = jnp.sqrt(jnp.where(safe, angle_sq, 1.0))
    half = 0.5 * jnp.where(safe, angle, 0.0)
    # sin(θ/2)/θ → 1/2 as θ → 0.
    scale = jnp.where(safe, jnp.sin(half) / angle, 0.5)
    return jnp.concatenate([jnp.cos(half)[None], scale * v])


def quat_to_axis_angle(q: jax.Array) -> jax.Array:
    """Axis-angle vector (angle in [0, π]) of a unit quaternion; [4] -> [3]."""
    q = q * jnp.where(q[0] < 0, -1.0, 1.0)
    s = jnp.linalg.norm(q[1:])
    angle = 2.0 * jnp.arctan2(s, q[0])
    safe = s > 1e-9
    return q[1:] * jnp.where(safe, angle / jnp.where(safe, s, 1.0), 2.0)


def axis_angle_quat(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Quaternion of the rotation by `angle` about the unit `axis`; [3], [] -> [4]."""
    return jnp.concatenate([jnp.cos(0.5 * angle)[None], jnp.sin(0.5 * angle) * axis])


def euler_zyx_to_mat(yaw: jax.Array, pitch: jax.Array, roll: jax.Array) -> jax.Array:
    """R = Rz(yaw) · Ry(pitch) · Rx(roll) (intrinsic z-y'-x''); [] x3 -> [3, 3]."""
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    cp, sp = jnp.cos(pitch), jnp.sin(pitch)
    cr, sr = jnp.cos(roll), jnp.sin(roll)
    return jnp.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def euler_zyx_to_quat(yaw: jax.Array, pitch: jax.Array, roll: jax.Array) -> jax.Array:
    """Quaternion of Rz(yaw) · Ry(pitch) · Rx(roll); [] x3 -> [4]."""
    cy, sy = jnp.cos(0.5 * yaw), jnp.sin(0.5 * yaw)
    cp, sp = jnp.cos(0.5 * pitch), jnp.sin(0.5 * pitch)
    cr, sr = jnp.cos(0.5 * roll), jnp.sin(0.5 * roll)
    return jnp.stack([
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ])


def mat_to_euler_zyx(r: jax.Array) -> jax.Array:
    """(yaw, pitch, roll) with R = Rz·Ry·Rx, pitch in [-π/2, π/2]; [3, 3] -> [3]."""
    pitch = jnp.arcsin(jnp.clip(-r[2, 0], -1.0, 1.0))
    yaw = jnp.arctan2(r[1, 0], r[0, 0])
    roll = jnp.arctan2(r[2, 1], r[2, 2])
    return jnp.stack([yaw, pitch, roll])


def yaw_quat(yaw: jax.Array) -> jax.Array:
    """Quaternion of a rotation about +z; [] -> [4]."""
    return jnp.stack([jnp.cos(0.5 * yaw), 0.0 * yaw, 0.0 * yaw, jnp.sin(0.5 * yaw)])


def compose(parent_pos, parent_quat, pos, quat):
    """World pose of a child given its parent's world pose and its pose in the parent frame."""
    return parent_pos + quat_rotate(parent_quat, pos), quat_mul(parent_quat, quat)


def quat_angle(q1: jax.Array, q2: jax.Array) -> jax.Array:
    """Angle (rad, in [0, π]) between two orientations; q and −q are the same; [4], [4] -> []."""
    dot = jnp.abs(jnp.sum(q1 * q2)) / (jnp.linalg.norm(q1) * jnp.linalg.norm(q2))
    # 2·atan2(‖q1×q2-ish‖, |dot|) is better conditioned than 2·acos near 0.
    sin_half = jnp.sqrt(jnp.maximum(1.0 - dot * dot, 0.0))
    return 2.0 * jnp.arctan2(sin_half, dot)


def pose_distance(p1: jax.Array, q1: jax.Array, p2: jax.Array, q2: jax.Array,
                  w_p: float = 1.0, w_q: float = 0.1) -> jax.Array:
    """Dist = sqrt(w_p‖p1−p2‖² + w_q·θ_err²) (eq. 7); [3], [4], [3], [4] -> []."""
    theta = quat_angle(q1, q2)
    sq = w_p * jnp.sum((p1 - p2) ** 2) + w_q * theta * theta
    return jnp.sqrt(jnp.maximum(sq, 1e-12)) * (sq > 1e-12)
