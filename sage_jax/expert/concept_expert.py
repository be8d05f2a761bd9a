"""The concept expert of one task (paper §3.2): the frozen pre-trained structural head
instantiates the task's concept from the target part's points in the episode's first frame
(P_s, P_k^0 and the object tokens), the dynamic head tracks P_k^t from Adapter(F_VLA), and
together they give the env's Guide — the instance the rewards and v* follow — for one of the
`sage.params` modes (GUIDANCE)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.expert import alignment, fit, tracker
from sage_jax.expert import structural as st
from sage_jax.guidance.guide import Guide
from sage_jax.nn.layers import Params
from sage_jax.sim.camera import Camera

# Where the guidance's concept parameters come from: the expert's P_s, P_k^0 and tracked
# P_k^t; its P_s with the simulator's P_k; or the simulator's P_s and P_k.
GUIDANCE = ("estimated", "gt_k", "gt_all")
NO_FIT = fit.FitConfig(steps=0)  # the head's estimate as it is


class ConceptExpert:
    """The pre-trained structural head in `directory` (frozen) for the concept `concept`, the
    dynamic head's config (its parameters are the trainer's) and how the first frame's
    instance is fitted to its points (`fit_cfg.steps` = 0: not at all)."""

    def __init__(self, directory: str, concept: str, mode: str,
                 tracker_cfg: tracker.TrackerConfig, fit_cfg: fit.FitConfig = NO_FIT):
        if mode not in GUIDANCE:
            raise ValueError(f"guidance '{mode}' unknown; allowed: {GUIDANCE}")
        self.structural, self.cfg, _ = st.load(directory)
        try:
            self.concept_id = self.cfg.concept_index(concept)
        except ValueError as e:
            raise ValueError(f"the concept expert in {directory}: {e}") from None
        # A held-out concept's head output is untrained: only its fit to the points guides.
        self.held_out = concept not in st.TRAINED_CONCEPTS
        if self.held_out and mode != "gt_all" and not fit_cfg.steps:
            raise ValueError(
                f"the concept '{concept}' is held out of the concept expert's pre-training "
                f"(trained: {list(st.TRAINED_CONCEPTS)}), so its estimate is untrained; fit "
                "it to each episode's first frame (sage.fit_steps > 0 with sage.fit_share=1), "
                "train a training category's task, or guide with sage.params=gt_all")
        self.mode = mode
        self.tracker_cfg = tracker_cfg
        self.fit_cfg = fit_cfg

    @property
    def token_dim(self) -> int:
        """Width of the structural encoder's tokens (and of its teacher features)."""
        return self.cfg.encoder.dim

    def init_tracker(self, key: jax.Array, feature_dim: int) -> Params:
        """The dynamic head's parameters for adapted features of width `feature_dim`."""
        return tracker.init(key, self.tracker_cfg, feature_dim, self.token_dim, st.OUTPUTS)

    def instance(self, points: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The frozen structural head on one first-frame part cloud [N, 3]: the concept's
        estimate (fractions of the ranges [MAX_PARAMS + 1], P_k^0 last) and the object tokens
        [G, D]."""
        own, tokens = st.instantiate(self.structural, self.cfg, self.concept_id, points)
        return jax.lax.stop_gradient(own), jax.lax.stop_gradient(tokens)

    def fit(self, own: jax.Array, points: jax.Array) -> jax.Array:
        """The head's estimate `own` [MAX_PARAMS + 1] fitted to its cloud [N, 3] in
        `fit_cfg.steps` Adam steps (expert/fit.py); as it is for 0 steps."""
        if not self.fit_cfg.steps:
            return own
        return jax.lax.stop_gradient(fit.fit_concept(self.cfg, self.concept_id, own, points,
                                                     self.fit_cfg))

    def track_logit(self, tracker_params: Params, adapted: jax.Array, own: jax.Array,
                    tokens: jax.Array) -> jax.Array:
        """The logit of P_k^t as a fraction of the estimated joint range, from one
        observation's Adapter(F_VLA) [N, D] and its first frame's instance (`instance`: the
        estimate [MAX_PARAMS + 1] and the object tokens [G, D]); []."""
        return tracker.logit(tracker_params, self.tracker_cfg, adapted, tokens, own)

    def guide(self, blueprint, own: jax.Array, fraction: jax.Array, true: Guide) -> Guide:
        """One env's guide: the first frame's instance `own` (free parameters, P_s; P_k^0
        only for `estimated`) unless `gt_all`, where the `true` instance's, and the tracked
        P_k^t `fraction` (used by `estimated`; carried by all, so its error is logged)."""
        if self.mode == "gt_all":
            p, p_s, q0 = true.params, true.p_s, true.q0
        else:
            p = blueprint.unflatten(st.decode(self.cfg, jnp.int32(self.concept_id), own))
            if "target" in p:  # the instruction names the part
                p = {**p, "target": true.params["target"]}
            p_s = blueprint.structural_params(p)
            lo, hi = p_s.joint_range[0], p_s.joint_range[1]
            q0 = lo + own[-1] * (hi - lo) if self.mode == "estimated" else true.q0
        lo, hi = p_s.joint_range[0], p_s.joint_range[1]
        return Guide(params=p, p_s=p_s, q0=q0, q=lo + fraction * (hi - lo),
                     tracked=jnp.asarray(self.mode == "estimated"))

    def teacher_features(self, camera: Camera, point_maps: jax.Array) -> jax.Array:
        """L_align's teacher with this expert: its encoder's tokens of one frame's patch point
        maps; [P, p² · 3] -> [P, D]."""
        return alignment.encoder_features(self.structural["encoder"], self.cfg.encoder, camera,
                                          point_maps)
