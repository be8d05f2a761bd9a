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
    moved_pose,
)
from sage_jax.types import PyTreeNode

# Every guide's G_set has this many grasps (every handle asset's, and a concept class's
# generic set), so that an estimated guide can take the true one's place in the env state.
NUM_GRASPS = 6


class Guide(PyTreeNode):
    """The instance φ_prog, φ_afford and v* are computed from: P_s, the grasp set G_set at
    P_k = 0 in the world frame (`grasps`: [NUM_GRASPS, 3], [NUM_GRASPS, 4]; it moves with the
    part), P_k^0 [] and a tracker's P_k^t [], the latter used only where `tracked` [] (else
    the simulator's). An episode starts with the true instance (`true_guide`); a concept
    expert replaces it with its estimate (expert/concept_expert.py): a concept's, rebuilt by
    its blueprint, or a concept class's generic part (concepts/classes.py)."""

    p_s: StructuralParams
    grasps: Grasps
    q0: jax.Array
    q: jax.Array
    tracked: jax.Array


def blueprint_guide(blueprint: Blueprint, params: Params, p_s: StructuralParams,
                    q0: jax.Array, q: jax.Array, tracked: jax.Array) -> Guide:
    """The guide of a blueprint's instance `params` (its P_s `p_s`): G_set from its handle."""
    grasps = blueprint.grasp_set(params, p_s, KinematicParams(q=jnp.zeros_like(q0)))
    if grasps.pos.shape[0] != NUM_GRASPS:
        raise ValueError(f"the blueprint '{blueprint.name}' has {grasps.pos.shape[0]} grasps "
                         f"in its G_set; a guide carries {NUM_GRASPS}")
    return Guide(p_s=p_s, grasps=grasps, q0=q0, q=q, tracked=tracked)


def true_guide(blueprint: Blueprint, params: Params, p_s: StructuralParams,
               q0: jax.Array) -> Guide:
    """The simulator's instance as the guide (P_k^t untracked: the simulator's)."""
    return blueprint_guide(blueprint, params, p_s, q0, q0, jnp.zeros((), bool))


def guided_q(guide: Guide, q_sim: jax.Array) -> jax.Array:
    """P_k^t as the guidance sees it: the guide's where tracked, else `q_sim`; []."""
    return jnp.where(guide.tracked, guide.q, q_sim)


def guided_grasps(guide: Guide, q_sim: jax.Array) -> Grasps:
    """G_set of the guide's instance at the guided P_k^t, in the world frame; [K, 3], [K, 4]."""
    pk = KinematicParams(q=guided_q(guide, q_sim))
    moved = jax.vmap(lambda p, q: moved_pose(guide.p_s, pk, p, q))(guide.grasps.pos,
                                                                  guide.grasps.quat)
    return Grasps(pos=moved.pos, quat=moved.quat)


def kcs_target(goal_sign: float, guide: Guide, tcp_pos: jax.Array, tcp_quat: jax.Array,
               q_sim: jax.Array, grasps: Grasps | None = None) -> jax.Array:
    """v*_t of the guide at its grasp nearest the TCP (the point the gripper holds), signed
    toward the goal (`grasps`: the guide's G_set where already computed); [3]."""
    grasps = guided_grasps(guide, q_sim) if grasps is None else grasps
    grasp, _ = grasps.nearest(tcp_pos, tcp_quat)
    return interaction_direction(guide.p_s, grasp, goal_sign)


def tracking_error(guide: Guide, q_sim: jax.Array, joint_range: jax.Array) -> jax.Array:
    """|P_k^t of the guide − the simulator's| as a fraction of the true joint range [2]; []."""
    return jnp.abs(guide.q - q_sim) / (joint_range[1] - joint_range[0])
