"""The concept expert of one task (paper §3.2): the frozen pre-trained structural head
instantiates the task's concept from the target part's points in the episode's first frame
(P_s, P_k^0 and the object tokens), the dynamic head tracks P_k^t from Adapter(F_VLA), and
together they give the env's Guide — the instance the rewards and v* follow — for one of the
`sage.params` modes (GUIDANCE).

Two paths read the first frame (PATHS): `concept` instantiates the task's own concept (its
blueprint rebuilds P_s and G_set), `class` identifies the part's shared concept class from the
points and instantiates the class's generic part (concepts/classes.py), which is what a
category held out of pre-training shares with the training ones."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.concepts import classes
from sage_jax.expert import alignment, fit, tracker
from sage_jax.expert import structural as st
from sage_jax.guidance.guide import Guide, blueprint_guide
from sage_jax.nn.layers import Params
from sage_jax.sim.camera import Camera

# Where the guidance's concept parameters come from: the expert's P_s, P_k^0 and tracked
# P_k^t; its P_s with the simulator's P_k; or the simulator's P_s and P_k.
GUIDANCE = ("estimated", "gt_k", "gt_all")
# Which instance the first frame gives: the task's concept, or its concept class's generic
# part; `auto` is the class for a concept held out of pre-training, else the concept.
PATHS = ("auto", "concept", "class")
NO_FIT = fit.FitConfig(steps=0)  # the head's estimate as it is
# A class's estimated joint range is kept this wide at least (m or rad), so that ΔP_k as a
# fraction of it stays finite.
MIN_CLASS_SPAN = 0.01
# The class path's estimate: the identified class (one-hot), the cloud's centroid [3], then
# the class's generic estimate (st.GENERIC_OUTPUTS, P_k^0 last).
CLASS_OUTPUTS = st.NUM_CLASSES + 3 + st.GENERIC_OUTPUTS


def class_estimate(out: st.HeadOutput) -> jax.Array:
    """The class path's estimate [CLASS_OUTPUTS] from the structural head's output: the class
    its classifier names and that class's generic estimate."""
    concept_class = jnp.argmax(out.class_logits)
    return jnp.concatenate([jax.nn.one_hot(concept_class, st.NUM_CLASSES), out.centroid,
                            out.generic[concept_class]])


def split_class_estimate(own: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """A class estimate [CLASS_OUTPUTS] as (class [] int32, centroid [3], generic estimate
    [GENERIC_OUTPUTS])."""
    k = st.NUM_CLASSES
    return jnp.argmax(own[:k]).astype(jnp.int32), own[k:k + 3], own[k + 3:]


class ConceptExpert:
    """The pre-trained structural head in `directory` (frozen) for the concept `concept`, the
    dynamic head's config (its parameters are the trainer's) and how the first frame's
    instance is fitted to its points (`fit_cfg.steps` = 0: not at all), along `path`
    (PATHS)."""

    def __init__(self, directory: str, concept: str, mode: str,
                 tracker_cfg: tracker.TrackerConfig, fit_cfg: fit.FitConfig = NO_FIT,
                 path: str = "auto"):
        if path not in PATHS:
            raise ValueError(f"sage.path '{path}' unknown; allowed: {', '.join(PATHS)}")
        self.structural, self.cfg, _ = st.load(directory)
        try:
            self.concept_id = self.cfg.concept_index(concept)
        except ValueError as e:
            raise ValueError(f"the concept expert in {directory}: {e}") from None
        # A held-out concept's own head output is untrained: its class's is not.
        self.held_out = concept not in st.TRAINED_CONCEPTS
        self.concept = concept
        self.path = ("class" if self.held_out else "concept") if path == "auto" else path
        if self.path == "class" and self.cfg.class_instruction:
            raise ValueError(f"the concept expert in {directory} names the class from the "
                             "instruction too; the class path reads the points alone")
        self.tracker_cfg = tracker_cfg
        self.fit_cfg = fit_cfg
        self.check(mode)
        self.mode = mode

    def check(self, mode: str) -> None:
        """Refuse a mode outside GUIDANCE, or one this expert cannot guide by: a held-out
        concept's own, untrained estimate, unfitted."""
        if mode not in GUIDANCE:
            raise ValueError(f"guidance '{mode}' unknown; allowed: {GUIDANCE}")
        if (self.path == "concept" and self.held_out and mode != "gt_all"
                and not self.fit_cfg.steps):
            raise ValueError(
                f"the concept '{self.concept}' is held out of the concept expert's pre-training "
                f"(trained: {list(st.TRAINED_CONCEPTS)}), so its own estimate is untrained; "
                "guide it by its concept class (sage.path=class), fit it to each episode's "
                "first frame (sage.fit_steps > 0 with sage.fit_share=1), or guide with "
                "sage.params=gt_all")

    @property
    def token_dim(self) -> int:
        """Width of the structural encoder's tokens (and of its teacher features)."""
        return self.cfg.encoder.dim

    @property
    def estimate_dim(self) -> int:
        """Width E of the first frame's estimate (`instance`): the concept's or the class's."""
        return st.OUTPUTS if self.path == "concept" else CLASS_OUTPUTS

    def init_tracker(self, key: jax.Array, feature_dim: int) -> Params:
        """The dynamic head's parameters for adapted features of width `feature_dim`."""
        return tracker.init(key, self.tracker_cfg, feature_dim, self.token_dim,
                            self.estimate_dim)

    def instance(self, points: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The frozen structural head on one first-frame part cloud [N, 3]: the estimate [E]
        (the concept's free parameters and P_k^0 as fractions of their ranges, or the class
        path's `class_estimate`; P_k^0 last either way) and the object tokens [G, D]."""
        out = st.apply(self.structural, self.cfg, points)
        own = (out.estimates[self.concept_id] if self.path == "concept"
               else class_estimate(out))
        return jax.lax.stop_gradient(own), jax.lax.stop_gradient(out.tokens)

    def fit(self, own: jax.Array, points: jax.Array) -> jax.Array:
        """The head's estimate `own` [E] fitted to its cloud [N, 3] in `fit_cfg.steps` Adam
        steps (expert/fit.py; a class estimate's class and centroid stay); as it is for 0
        steps."""
        if not self.fit_cfg.steps:
            return own
        if self.path == "concept":
            fitted = fit.fit_concept(self.cfg, self.concept_id, own, points, self.fit_cfg)
        else:
            concept_class, centroid, generic = split_class_estimate(own)
            fitted = own.at[-st.GENERIC_OUTPUTS:].set(
                fit.fit_class(generic, concept_class, centroid, points, self.fit_cfg))
        return jax.lax.stop_gradient(fitted)

    def track_logit(self, tracker_params: Params, adapted: jax.Array, own: jax.Array,
                    tokens: jax.Array) -> jax.Array:
        """The logit of P_k^t as a fraction of the estimated joint range, from one
        observation's Adapter(F_VLA) [N, D] and its first frame's instance (`instance`: the
        estimate [E] and the object tokens [G, D]); []."""
        return tracker.logit(tracker_params, self.tracker_cfg, adapted, tokens, own)

    def guide(self, blueprint, own: jax.Array, fraction: jax.Array, params, p_s,
              q0: jax.Array, mode: jax.Array | None = None) -> Guide:
        """One env's guide: the first frame's instance `own` [E] (P_s, G_set; P_k^0 only for
        `estimated`) unless `gt_all`, where the simulator's (`params` of `blueprint`, `p_s`,
        `q0`), and the tracked P_k^t `fraction` (used by `estimated`; carried by all, so its
        error is logged). `mode`: an index into GUIDANCE [] (a sweep member's, traced), else
        the expert's own."""
        if mode is None:
            return self._guide_as(self.mode, blueprint, own, fraction, params, p_s, q0)
        guides = [self._guide_as(m, blueprint, own, fraction, params, p_s, q0)
                  for m in GUIDANCE]
        return jax.tree.map(lambda *each: jnp.stack(each)[mode], *guides)

    def _guide_as(self, mode: str, blueprint, own: jax.Array, fraction: jax.Array, params,
                  p_s, q0: jax.Array) -> Guide:
        """`guide` under the GUIDANCE mode `mode`."""
        tracked = jnp.asarray(mode == "estimated")
        if mode == "gt_all":
            lo, hi = p_s.joint_range[0], p_s.joint_range[1]
            return blueprint_guide(blueprint, params, p_s, q0, lo + fraction * (hi - lo),
                                   tracked)
        if self.path == "class":
            return self._class_guide(own, fraction, q0, mode == "estimated")
        p = blueprint.unflatten(st.decode(self.cfg, jnp.int32(self.concept_id), own))
        if "target" in p:  # the instruction names the part
            p = {**p, "target": params["target"]}
        est = blueprint.structural_params(p)
        lo, hi = est.joint_range[0], est.joint_range[1]
        own_q0 = lo + own[-1] * (hi - lo) if mode == "estimated" else q0
        return blueprint_guide(blueprint, p, est, own_q0, lo + fraction * (hi - lo), tracked)

    def _class_guide(self, own: jax.Array, fraction: jax.Array, q0: jax.Array,
                     estimated: bool) -> Guide:
        """The class path's guide: the generic part of the identified class, its joint range
        at least MIN_CLASS_SPAN wide, G_set from its handle box (`classes.generic_grasps`);
        P_k^0 and P_k^t its own where `estimated`, else the simulator's."""
        concept_class, centroid, generic = split_class_estimate(own)
        part, u0 = st.decode_generic(generic, concept_class, centroid)
        lo = part.joint_range[0]
        hi = jnp.maximum(part.joint_range[1], lo + MIN_CLASS_SPAN)
        part = part.replace(joint_range=jnp.stack([lo, hi]))
        return Guide(p_s=classes.structural_params(part, concept_class != classes.SLIDE),
                     grasps=classes.generic_grasps(part),
                     q0=lo + u0 * (hi - lo) if estimated else q0,
                     q=lo + fraction * (hi - lo), tracked=jnp.asarray(estimated))

    def teacher_features(self, camera: Camera, point_maps: jax.Array) -> jax.Array:
        """L_align's teacher with this expert: its encoder's tokens of one frame's patch point
        maps; [P, p² · 3] -> [P, D]."""
        return alignment.encoder_features(self.structural["encoder"], self.cfg.encoder, camera,
                                          point_maps)
