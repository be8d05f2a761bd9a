"""The concept expert as a guide of a batch of envs: from each env's observation, the
instance its rewards and v* follow (paper §3.2). The frozen structural head instantiates the
concept from the first frame's part points; the dynamic head tracks P_k^t from Adapter(F_VLA);
with test-time fitting, each episode's instance is fitted once, at its first step."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from sage_jax.expert import alignment
from sage_jax.expert.concept_expert import ConceptExpert
from sage_jax.guidance.guide import Guide

# The guided observation's keys: the first frame's instance the dynamic head's loss reads.
ESTIMATE, TOKENS = "object_estimate", "object_tokens"
# (policy params, batched observations [B, ...]) -> F_VLA [B, T, D]
Features = Callable[[dict, dict[str, jax.Array]], jax.Array]


class ExpertGuide:
    """`guide(params, state) -> state` for a batched env state [B]: the concept expert's guide
    in `state.info.guide`, and its first-frame instance in the observation
    (`object_estimate` [B, E], `object_tokens` [B, G, D]), where the dynamic
    head's loss reads it. `fits_per_step` > 0 fits at most that many starting episodes per
    step (all of them when the whole batch starts)."""

    def __init__(self, expert: ConceptExpert, blueprint, features: Features,
                 fits_per_step: int = 0):
        self.expert = expert
        self.blueprint = blueprint
        self.features = features
        self.fits_per_step = fits_per_step

    def track_logits(self, params: dict, f_vla: jax.Array, obs: dict[str, jax.Array]
                     ) -> jax.Array:
        """The logits of P_k^t (a fraction of the estimated range) for guided observations
        [N, ...] from their F_VLA [N, T, D]; [N]."""
        def one(f: jax.Array, o: dict[str, jax.Array]) -> jax.Array:
            adapted = alignment.adapter(params["adapter"], f)
            return self.expert.track_logit(params["tracker"], adapted, o[ESTIMATE], o[TOKENS])
        return jax.vmap(one)(f_vla, obs)

    def __call__(self, params: dict, state: Any, mode: jax.Array | None = None) -> Any:
        """The guided state; `mode`: an index into GUIDANCE [] (a sweep member's), else the
        expert's own. The structural head and the guide's rebuild run only in a step where
        some episode starts; later steps carry the episode's instance and move its P_k^t."""
        info, starting = state.info, state.info.step == 0
        own, tokens = self._first_frame_instance(state.obs, starting)
        obs = {**state.obs, ESTIMATE: own, TOKENS: tokens}
        fraction = jax.nn.sigmoid(self.track_logits(params, self.features(params, obs), obs))
        lo, hi = info.guide.p_s.joint_range[:, 0], info.guide.p_s.joint_range[:, 1]
        kept = info.guide.replace(q=lo + fraction * (hi - lo))

        def started() -> Guide:
            fitted = (self._fitted(own, state.obs["object_points"], starting)
                      if self.fits_per_step else own)
            return where_envs(starting, self._guides(fitted, fraction, info, mode), kept)

        guide = jax.lax.cond(jnp.any(starting), started, lambda: kept)
        return state.replace(obs=obs, info=info.replace(guide=guide))

    def _first_frame_instance(self, obs: dict[str, jax.Array], starting: jax.Array
                              ) -> tuple[jax.Array, jax.Array]:
        """The structural head's estimate [B, E] and object tokens [B, G, D] of each episode's
        first-frame part cloud: computed where an episode starts (`starting` [B]), carried
        from the guided observation elsewhere."""
        heads = lambda: jax.vmap(self.expert.instance)(obs["object_points"])  # noqa: E731
        if ESTIMATE not in obs:  # fresh envs, before their first guide
            return heads()
        carried = (obs[ESTIMATE], obs[TOKENS])
        return jax.lax.cond(jnp.any(starting), lambda: where_envs(starting, heads(), carried),
                            lambda: carried)

    def _guides(self, own: jax.Array, fraction: jax.Array, info: Any,
                mode: jax.Array | None = None) -> Guide:
        """The guides [B] from the estimates [B, E] and tracked fractions [B]."""
        one = functools.partial(self.expert.guide, self.blueprint, mode=mode)
        return jax.vmap(one)(own, fraction, info.params, info.p_s, info.q0)

    def _fitted(self, own: jax.Array, points: jax.Array, starting: jax.Array) -> jax.Array:
        """The estimates [B, E] with the starting episodes' (`starting` [B]) fitted to their
        first frame's points [B, N, 3]: all when all start, else at most `fits_per_step`; the
        rest keep the head's."""
        fit, b = jax.vmap(self.expert.fit), own.shape[0]

        def fit_some() -> jax.Array:
            envs = jnp.nonzero(starting, size=self.fits_per_step, fill_value=b)[0]
            pick = lambda x: x[jnp.minimum(envs, b - 1)]  # noqa: E731
            return own.at[envs].set(fit(pick(own), pick(points)), mode="drop")

        return jax.lax.cond(jnp.all(starting), lambda: fit(own, points), fit_some)


def where_envs(mask: jax.Array, new: Any, old: Any) -> Any:
    """`new` where `mask` [B], else `old`, leaf by leaf (pytrees of [B, ...] arrays)."""
    return jax.tree.map(lambda n, o: jnp.where(mask.reshape((-1,) + (1,) * (n.ndim - 1)), n, o),
                        new, old)
