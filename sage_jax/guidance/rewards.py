"""Concept-derived rewards (paper §3.4): the terms φ_prog, φ_afford, R_AC and r_t, and
`ConceptReward`, the reward function an env is built with. Every function is for one instance;
vmap adds the batch.

P_k enters φ_prog as a fraction of the joint range (ΔP_k / range), so that σ = 1 means the same
on a 0.3 m slide and on a 1.6 rad hinge (the paper leaves the unit open); ΔP_k^goal is the
change success requires, half the range toward the goal.

Beside the paper's forms, three switches (RewardConfig): `progress=one_sided` (φ_prog stops
falling once the part is past the goal), `shaping=potential` (the dense part as a potential
difference λ·(γ·Φ(s') − Φ(s)) with Φ = R_AC, Ng, Harada & Russell 1999) and
`success=terminal` (the success indicator paid once, at the episode's last step, from the
latched flag: the paper's binary success instead of a per-step indicator).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sage_jax.concepts.assets import Grasps
from sage_jax.concepts.blueprints import Blueprint, Params, StructuralParams
from sage_jax.concepts.transforms import pose_distance
from sage_jax.guidance.guide import Guide, guided_grasps, guided_q, tracking_error, true_guide
from sage_jax.types import EpisodeContext

REWARD_MODES = ("concept", "sparse")
PROGRESS_FORMS = ("paper", "one_sided")
SHAPINGS = ("none", "potential")
SUCCESS_SIGNALS = ("step", "terminal")
# Allowed range of each weight: (low, high, low included).
REWARD_RANGES = {"alpha": (0.0, 1.0, True), "w_prog": (0.0, float("inf"), True),
                 "w_afford": (0.0, float("inf"), True), "sigma": (0.0, float("inf"), False),
                 "rho": (0.0, float("inf"), False), "w_p": (0.0, float("inf"), True),
                 "w_q": (0.0, float("inf"), True), "lambda_shape": (0.0, float("inf"), True)}


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Reward weights; the defaults are the paper's (α, w_prog, w_afford, σ, ρ).

    `mode`: "concept" gives r_t = α·I_success + (1−α)·R_AC; "sparse" gives r_t = I_success
    (α = 1, the success-only baseline). w_p, w_q weigh position (m²) and angle (rad²) in Dist.
    `progress`: φ_prog as the paper's ("paper") or "one_sided"; `shaping`: the dense part as
    (1−α)·R_AC ("none") or "potential", λ_shape·(γ·Φ(s') − Φ(s)); `success`: I_success each
    step ("step") or once at the episode's end ("terminal").
    """

    mode: str = "concept"
    alpha: float = 0.8
    w_prog: float = 2.0
    w_afford: float = 1.0
    sigma: float = 1.0
    rho: float = 1.0
    w_p: float = 1.0
    w_q: float = 0.1
    progress: str = "paper"
    shaping: str = "none"
    lambda_shape: float = 1.0
    success: str = "step"

    def __post_init__(self):
        for name, allowed in (("mode", REWARD_MODES), ("progress", PROGRESS_FORMS),
                              ("shaping", SHAPINGS), ("success", SUCCESS_SIGNALS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"reward {name} '{getattr(self, name)}' unknown; allowed: "
                                 f"{', '.join(allowed)}")
        for name, (lo, hi, closed) in REWARD_RANGES.items():
            value = getattr(self, name)
            if not isinstance(value, (int, float)):
                continue  # a sweep's traced value, checked as a number when it was configured
            inside = (lo <= value if closed else lo < value) and value <= hi
            if not inside:
                allowed = f"{'[' if closed else '('}{lo}, {hi}]"
                raise ValueError(f"reward '{name}' must be in {allowed}, got {value}")


def phi_prog(dpk: jax.Array, dpk_goal: jax.Array, sigma: float | jax.Array) -> jax.Array:
    """Kinematic progress φ_prog = exp(−‖ΔP_k^t − ΔP_k^goal‖² / σ) (eq. 5); [...], [...] -> []."""
    err = jnp.atleast_1d(dpk - dpk_goal)
    return jnp.exp(-jnp.sum(err * err) / sigma)


def phi_prog_one_sided(dpk: jax.Array, dpk_goal: jax.Array,
                       sigma: float | jax.Array) -> jax.Array:
    """One-sided progress: exp(−max(0, |ΔP_k^goal| − ΔP_k^t·sign(ΔP_k^goal))² / σ), 1 at and
    past the goal, non-decreasing toward it; [], [] -> []."""
    err = jnp.maximum(0.0, jnp.abs(dpk_goal) - dpk * jnp.sign(dpk_goal))
    return jnp.exp(-err * err / sigma)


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


def shaped_dense(potential: jax.Array, previous: jax.Array, weight: float | jax.Array,
                 gamma: float) -> jax.Array:
    """The potential-based dense reward λ·(γ·Φ(s') − Φ(s)); [], [] -> []."""
    return weight * (gamma * potential - previous)


def reward_terms(cfg: RewardConfig, goal_sign: float, guide: Guide, tcp_pos: jax.Array,
                 tcp_quat: jax.Array, q_sim: jax.Array, success: jax.Array,
                 episode: EpisodeContext, gamma: float = 1.0) -> dict[str, jax.Array]:
    """Every reward term of one state and the total r_t = reward_success + reward_dense: the
    simulator's success [] and φ_prog, φ_afford from the guide at the simulator's P_k^t `q_sim`
    and TCP pose; with shaping, also Φ(s') ("potential") for the next step."""
    lo, hi = guide.p_s.joint_range[0], guide.p_s.joint_range[1]
    dpk = (guided_q(guide, q_sim) - guide.q0) / (hi - lo)
    grasps = guided_grasps(guide, q_sim)
    return combined_terms(cfg, progress_term(cfg, dpk, goal_sign),
                          phi_afford(tcp_pos, tcp_quat, grasps.pos, grasps.quat, cfg.rho,
                                     cfg.w_p, cfg.w_q),
                          success, success_signal(cfg, success, episode), episode.potential,
                          gamma)


def success_signal(cfg: RewardConfig, success: jax.Array, episode: EpisodeContext
                   ) -> jax.Array:
    """The success indicator paid at a state: its own success ("step"), or, with
    `success=terminal`, the latched flag at the episode's last step only; [] -> []."""
    if cfg.success == "step":
        return success
    return episode.final & (episode.succeeded | success)


def uses_potential(cfg: RewardConfig) -> bool:
    """Whether the env must carry Φ of the last state (potential shaping)."""
    return cfg.mode == "concept" and cfg.shaping == "potential"


def progress_term(cfg: RewardConfig, dpk: jax.Array, goal_sign: float) -> jax.Array:
    """φ_prog of the config's form at ΔP_k (a fraction of the joint range), the goal half the
    range toward `goal_sign`; [] -> []."""
    progress = phi_prog_one_sided if cfg.progress == "one_sided" else phi_prog
    return progress(dpk, 0.5 * goal_sign, cfg.sigma)


def combined_terms(cfg: RewardConfig, prog: jax.Array, afford: jax.Array, success: jax.Array,
                   indicator: jax.Array, previous: jax.Array, gamma: float = 1.0
                   ) -> dict[str, jax.Array]:
    """R_AC (eq. 8) of φ_prog and φ_afford and r_t = reward_success + reward_dense (eq. 1, or
    the potential difference from Φ(s) = `previous`), `indicator` the success signal paid;
    {name: []}."""
    r_ac = concept_reward(prog, afford, cfg.w_prog, cfg.w_afford)
    alpha = 1.0 if cfg.mode == "sparse" else cfg.alpha
    terms = {"success": success, "phi_prog": prog, "phi_afford": afford, "r_ac": r_ac,
             "reward_success": alpha * indicator.astype(r_ac.dtype)}
    if cfg.mode == "sparse":
        terms["reward_dense"] = jnp.zeros_like(r_ac)
    elif cfg.shaping == "potential":
        terms["reward_dense"] = shaped_dense(r_ac, previous, cfg.lambda_shape, gamma)
        terms["potential"] = r_ac
    else:  # r_t = α·I_success + (1−α)·R_AC, eq. 1
        terms["reward_dense"] = total_reward(jnp.zeros((), bool), r_ac, alpha)
    terms["reward"] = terms["reward_success"] + terms["reward_dense"]
    return terms


def recorded_terms(cfg: RewardConfig, goal_sign: float, concept: dict[str, jax.Array],
                   success: jax.Array, episode_success: jax.Array, final: jax.Array
                   ) -> dict[str, jax.Array]:
    """The reward terms of one recorded step under `cfg`, as the env computed them with the
    simulator's instance guiding, from a dataset's `concept/*` arrays (TCP pose [3], [4],
    P_k^t [], P_k^0 [], joint range [2], G_set [K, 3], [K, 4]), the step's success and latched
    success (floats) and whether it ended the episode []; not for potential shaping (Φ of the
    episode's first state is not recorded)."""
    lo, hi = concept["joint_range"][0], concept["joint_range"][1]
    dpk = (concept["q"] - concept["q0"]) / (hi - lo)
    afford = phi_afford(concept["tcp_pos"], concept["tcp_quat"], concept["grasp_pos"],
                        concept["grasp_quat"], cfg.rho, cfg.w_p, cfg.w_q)
    indicator = success if cfg.success == "step" else jnp.where(final, episode_success, 0.0)
    return combined_terms(cfg, progress_term(cfg, dpk, goal_sign), afford, success,
                          indicator, jnp.zeros_like(afford))


@dataclasses.dataclass(frozen=True)
class ConceptReward:
    """The reward function of one task (what `ArticulationEnv` is built with): the episode's
    first guide, and the terms of a state (`reward_terms`); with `log_tracking` also the
    guide's P_k^t error (`tracking_error`). `gamma` is the shaping's γ (the algorithm's
    discount; 1 for GRPO's undiscounted return)."""

    blueprint: Blueprint
    goal_sign: float
    config: RewardConfig = RewardConfig()
    log_tracking: bool = False
    gamma: float = 1.0

    @property
    def uses_potential(self) -> bool:
        """Whether the env must carry Φ of the last state (potential shaping)."""
        return uses_potential(self.config)

    def initial_guide(self, params: Params, p_s: StructuralParams, q0: jax.Array) -> Guide:
        """The guide a new episode starts with: the true instance."""
        return true_guide(self.blueprint, params, p_s, q0)

    def __call__(self, guide: Guide, tcp_pos: jax.Array, tcp_quat: jax.Array,
                 q_sim: jax.Array, joint_range: jax.Array, success: jax.Array,
                 episode: EpisodeContext) -> dict[str, jax.Array]:
        """The terms of one state: TCP pose [3], [4], the simulator's P_k^t [], the true joint
        range [2], success [] and the episode's context; {name: []}."""
        terms = reward_terms(self.config, self.goal_sign, guide, tcp_pos, tcp_quat, q_sim,
                             success, episode, self.gamma)
        if self.log_tracking:
            terms["tracking_error"] = tracking_error(guide, q_sim, joint_range)
        return terms


def staged_phi(stage: jax.Array, phi: jax.Array, num_stages: int) -> jax.Array:
    """φ of a K-stage task: (k + φ_k) / K, the done stages counting in full, so finishing a
    stage never lowers R_AC and R_AC keeps the range of a one-stage task; [], [] -> []."""
    return (stage.astype(phi.dtype) + jnp.where(stage < num_stages, phi, 0.0)) / num_stages


@dataclasses.dataclass(frozen=True)
class StagedReward:
    """The reward function of a staged task (`StagedEnv`): φ_prog of the active stage's
    progress (1 at its goal, which enters as the half-range goal of `progress_term` so σ
    means what it does for a joint), φ_afford to its object's grasps, both as `staged_phi`;
    the rest as `ConceptReward`."""

    num_stages: int
    config: RewardConfig = RewardConfig()
    gamma: float = 1.0

    @property
    def uses_potential(self) -> bool:
        """Whether the env must carry Φ of the last state (potential shaping)."""
        return uses_potential(self.config)

    def __call__(self, stage: jax.Array, progress: jax.Array, tcp_pos: jax.Array,
                 tcp_quat: jax.Array, grasps: Grasps, success: jax.Array,
                 episode: EpisodeContext) -> dict[str, jax.Array]:
        """The terms of one state: the stage index [], its progress [], TCP pose [3], [4],
        its object's G_set [K, 3], [K, 4], success [] and the episode's context."""
        cfg = self.config
        prog = progress_term(cfg, 0.5 * progress, 1.0)
        afford = phi_afford(tcp_pos, tcp_quat, grasps.pos, grasps.quat, cfg.rho, cfg.w_p,
                            cfg.w_q)
        return combined_terms(cfg, staged_phi(stage, prog, self.num_stages),
                              staged_phi(stage, afford, self.num_stages), success,
                              success_signal(cfg, success, episode),
                              episode.potential, self.gamma)
