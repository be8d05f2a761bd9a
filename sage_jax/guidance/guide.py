"""The concept instance guidance follows (`Guide`) and what it gives at a state: the guided
P_k^t, the grasp set G_set in the world frame, v*_t and the tracker's error. Every function is
for one instance; vmap adds the batch."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import (
    Blueprint,
    KinematicParams,
    Params,
    StructuralParams,
    interaction_direction,
)
from sage_jax.types import PyTreeNode


class Guide(PyTreeNode):
    """The instance φ_prog, φ_afford and v* are computed from: free parameters, P_s, P_k^0 []
    and a tracker's P_k^t [], the latter used only where `tracked` [] (else the simulator's).
    An episode starts with the true instance (`true_guide`); a concept expert replaces it with
    its estimate (expert/concept_expert.py)."""

    params: Params
    p_s: StructuralParams
    q0: jax.Array
    q: jax.Array
    tracked: jax.Array


def true_guide(params: Params, p_s: StructuralParams, q0: jax.Array) -> Guide:
    """The simulator's instance as the guide (P_k^t untracked: the simulator's)."""
    return Guide(params=params, p_s=p_s, q0=q0, q=q0, tracked=jnp.zeros((), bool))


def guided_q(guide: Guide, q_sim: jax.Array) -> jax.Array:
    """P_k^t as the guidance sees it: the guide's where tracked, else `q_sim`; []."""
    return jnp.where(guide.tracked, guide.q, q_sim)


def guided_grasps(blueprint: Blueprint, guide: Guide, q_sim: jax.Array) -> Grasps:
    """G_set of the guide's instance at the guided P_k^t, in the world frame; [K, 3], [K, 4]."""
    return blueprint.grasp_set(guide.params, guide.p_s, KinematicParams(q=guided_q(guide, q_sim)))


def kcs_target(blueprint: Blueprint, goal_sign: float, guide: Guide, tcp_pos: jax.Array,
               tcp_quat: jax.Array, q_sim: jax.Array, grasps: Grasps | None = None
               ) -> jax.Array:
    """v*_t of the guide at its grasp nearest the TCP (the point the gripper holds), signed
    toward the goal (`grasps`: the guide's G_set where already computed); [3]."""
    grasps = guided_grasps(blueprint, guide, q_sim) if grasps is None else grasps
    grasp, _ = grasps.nearest(tcp_pos, tcp_quat)
    return interaction_direction(guide.p_s, grasp, goal_sign)


def tracking_error(guide: Guide, q_sim: jax.Array, joint_range: jax.Array) -> jax.Array:
    """|P_k^t of the guide − the simulator's| as a fraction of the true joint range [2]; []."""
    return jnp.abs(guide.q - q_sim) / (joint_range[1] - joint_range[0])
