"""Concept-derived rewards (paper §3.4). Every function is for one instance; vmap adds batch.

Reading of the paper: P_k enters φ_prog as a fraction of the joint range (ΔP_k / range), so that
σ = 1 means the same on a 0.3 m slide and on a 1.6 rad hinge; the paper leaves the unit open.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Reward weights; the defaults are the paper's (α, w_prog, w_afford, σ, ρ).

    `mode`: "concept" gives r_t = α·I_success + (1−α)·R_AC; "sparse" gives r_t = I_success
    (α = 1, the success-only baseline). w_p, w_q weigh position (m²) and angle (rad²) in Dist.
    """

    mode: str = "concept"
    alpha: float = 0.8
    w_prog: float = 2.0
    w_afford: float = 1.0
    sigma: float = 1.0
    rho: float = 1.0
    w_p: float = 1.0
    w_q: float = 0.1

    def __post_init__(self):
        if self.mode not in ("concept", "sparse"):
            raise ValueError(f"reward mode '{self.mode}' unknown; allowed: concept, sparse")
        for name in ("sigma", "rho"):
            if getattr(self, name) <= 0:
                raise ValueError(f"reward '{name}' must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"reward 'alpha' must be in [0, 1], got {self.alpha}")


def phi_prog(dpk: jax.Array, dpk_goal: jax.Array, sigma: float | jax.Array) -> jax.Array:
    """Kinematic progress φ_prog = exp(−‖ΔP_k^t − ΔP_k^goal‖² / σ) (eq. 5); [...], [...] -> []."""
    err = jnp.atleast_1d(dpk - dpk_goal)
    return jnp.exp(-jnp.sum(err * err) / sigma)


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


def phi_afford(tcp_pos: jax.Array, tcp_quat: jax.Array, grasp_pos: jax.Array,
               grasp_quat: jax.Array, rho: float = 1.0, w_p: float = 1.0,
               w_q: float = 0.1) -> jax.Array:
    """φ_afford = max_{G ∈ G_set} exp(−Dist(G_tcp, G)/ρ) (eq. 6); [3], [4], [K,3], [K,4] -> []."""
    dist = jax.vmap(lambda p, q: pose_distance(tcp_pos, tcp_quat, p, q, w_p, w_q))(
        grasp_pos, grasp_quat)
    return jnp.exp(-jnp.min(dist) / rho)


def concept_reward(phi_p: jax.Array, phi_a: jax.Array, w_prog: float = 2.0,
                   w_afford: float = 1.0) -> jax.Array:
    """R_AC = w_prog·φ_prog + w_afford·φ_afford (eq. 8); [], [] -> []."""
    return w_prog * phi_p + w_afford * phi_a


def total_reward(success: jax.Array, r_ac: jax.Array, alpha: float = 0.8) -> jax.Array:
    """r_t = α·I_success + (1−α)·R_AC (eq. 1); [], [] -> []."""
    return alpha * success.astype(r_ac.dtype) + (1.0 - alpha) * r_ac


def joint_success(dq: jax.Array, goal_sign: float, joint_range: jax.Array,
                  mode: str = "half_range") -> jax.Array:
    """Task success (paper appendix): the part moved more than half of its joint range toward
    the goal; mode "absolute" is the paper's looser alternative (motion > 0.01); [] -> bool []."""
    toward = goal_sign * dq
    if mode == "half_range":
        return toward > 0.5 * (joint_range[1] - joint_range[0])
    if mode == "absolute":
        return toward > 0.01
    raise ValueError(f"success mode '{mode}' unknown; allowed: half_range, absolute")
