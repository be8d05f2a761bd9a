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
            return self.expert.track_logit(params["tracker"], adapted, o["object_estimate"],
                                           o["object_tokens"])
        return jax.vmap(one)(f_vla, obs)

    def __call__(self, params: dict, state: Any, mode: jax.Array | None = None) -> Any:
        """The guided state; `mode`: an index into GUIDANCE [] (a sweep member's), else the
        expert's own."""
        own, tokens = jax.vmap(self.expert.instance)(state.obs["object_points"])
        obs = {**state.obs, "object_estimate": own, "object_tokens": tokens}
        fraction = jax.nn.sigmoid(self.track_logits(params, self.features(params, obs), obs))
        guide = (self._fitted(own, fraction, state, mode) if self.fits_per_step
                 else self._guides(own, fraction, state.info, mode))
        return state.replace(obs=obs, info=state.info.replace(guide=guide))

    def _guides(self, own: jax.Array, fraction: jax.Array, info: Any,
                mode: jax.Array | None = None) -> Guide:
        """The guides [B] from the estimates [B, E] and tracked fractions [B]."""
        one = functools.partial(self.expert.guide, self.blueprint, mode=mode)
        return jax.vmap(one)(own, fraction, info.params, info.p_s, info.q0)

    def _fitted(self, own: jax.Array, fraction: jax.Array, state: Any,
                mode: jax.Array | None = None) -> Guide:
        """The guides [B] with each episode's instance fitted once, at its first step: the
        starting envs' estimates `own` are fitted to their first frame's points (all when all
        start, else at most `fits_per_step`; the rest keep the head's); an env further into its
        episode keeps the instance it started with, its tracked P_k^t `fraction` [B] placed in
        its range."""
        expert, info, points = self.expert, state.info, state.obs["object_points"]
        starting = info.step == 0
        b = own.shape[0]

        def fit_some() -> jax.Array:
            envs = jnp.nonzero(starting, size=self.fits_per_step, fill_value=b)[0]
            pick = lambda x: x[jnp.minimum(envs, b - 1)]  # noqa: E731
            return own.at[envs].set(jax.vmap(expert.fit)(pick(own), pick(points)), mode="drop")

        branch = jnp.where(jnp.all(starting), 2, jnp.where(jnp.any(starting), 1, 0))
        fitted = jax.lax.switch(branch, [lambda: own, fit_some,
                                         lambda: jax.vmap(expert.fit)(own, points)])
        new = self._guides(fitted, fraction, info, mode)
        lo, hi = info.guide.p_s.joint_range[:, 0], info.guide.p_s.joint_range[:, 1]
        kept = info.guide.replace(q=lo + fraction * (hi - lo))
        return jax.tree.map(lambda n, k: jnp.where(
            starting.reshape((b,) + (1,) * (n.ndim - 1)), n, k), new, kept)
