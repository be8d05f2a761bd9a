"""Fitting a concept instance to the part it was read from: starting at the structural head's
estimate, Adam steps on the parameters lower the mean distance from the observed part's
points to the surface of the part rebuilt from them (the reliability metric of metrics.py).
A concept's parameters stay inside their ranges (the steps act on the logits of their range
fractions); a class's generic part moves rigidly (`CLASS_FITTED`). The head gives the start,
the points the detail it misses."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sage_jax.concepts import classes, library
from sage_jax.expert import metrics
from sage_jax.expert import structural as st


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """Adam steps on the instance and their learning rate (on range-fraction logits for a
    concept, in the head's decimetre units for a class's generic part)."""

    steps: int = 100
    learning_rate: float = 0.05


def rebuild(cfg: st.StructuralConfig, concept: int, estimate: jax.Array):
    """The blueprint of `cfg.concepts[concept]`, the instance's parameters and its P_k^0 [] from
    an estimate [MAX_PARAMS + 1] (P_k^0 as a fraction of the estimated range)."""
    blueprint = library.get(cfg.concepts[concept])
    params = blueprint.unflatten(st.decode(cfg, jnp.int32(concept), estimate))
    lo, hi = blueprint.structural_params(params).joint_range
    return blueprint, params, lo + estimate[-1] * (hi - lo)


def concept_distance(cfg: st.StructuralConfig, concept: int, estimate: jax.Array,
                     points: jax.Array) -> jax.Array:
    """Mean distance (m) from the points [N, 3] to the target part of `cfg.concepts[concept]`
    rebuilt from its estimate [MAX_PARAMS + 1] (`rebuild`); []."""
    blueprint, params, q = rebuild(cfg, concept, estimate)
    return jnp.mean(metrics.part_surface_distance(blueprint, params, q, points))


def class_distance(estimate: jax.Array, concept_class: jax.Array, centroid: jax.Array,
                   points: jax.Array) -> jax.Array:
    """Mean distance (m) from the points [N, 3] to the generic part of `concept_class` rebuilt
    from its estimate [GENERIC_OUTPUTS] (relative to the cloud's centroid [3]); []."""
    part, u_q = st.decode_generic(estimate, concept_class, centroid)
    q = part.joint_range[0] + u_q * (part.joint_range[1] - part.joint_range[0])
    return jnp.mean(metrics.box_surface_distance(part, concept_class != classes.SLIDE, q,
                                                 points))


# What the fit moves of a generic part (structural.GENERIC_OUTPUTS' layout): its joint origin
# and heading, a rigid registration of the head's part onto the points. Its axis, range and
# P_k^0 stay, since the part's surface at P_k^0 does not pin them (a slide's shift along its
# axis is the origin's or P_k^0's, a turn about a vertical hinge the heading's or P_k^0's; a
# free fit turned a drawer's axis by ~60°); so do its boxes, since the body's points would
# pull the small handle box off the handle (experiments/RESULTS.md, the class path).
CLASS_FITTED = np.zeros(st.GENERIC_OUTPUTS, bool)
CLASS_FITTED[0:5] = True


def _descend(loss, start: jax.Array, mask: jax.Array, cfg: FitConfig) -> jax.Array:
    """`cfg.steps` Adam steps on `loss` from `start` [F], moving only where `mask` [F]."""
    optimizer = optax.adam(cfg.learning_rate)

    def step(carry, _):
        x, opt_state = carry
        grad = jnp.where(mask, jax.grad(loss)(x), 0.0)
        updates, opt_state = optimizer.update(grad, opt_state)
        return (optax.apply_updates(x, updates), opt_state), None

    (x, _), _ = jax.lax.scan(step, (start, optimizer.init(start)), None, cfg.steps)
    return x


def fit_concept(cfg: st.StructuralConfig, concept: int, estimate: jax.Array, points: jax.Array,
                fit: FitConfig) -> jax.Array:
    """The estimate [MAX_PARAMS + 1] of `cfg.concepts[concept]` fitted to the points [N, 3]:
    its real parameters and P_k^0 move, each inside its range."""
    _, _, valid = st.param_bounds(cfg.concepts)
    mask = jnp.concatenate([jnp.asarray(valid[concept]), jnp.ones(1, bool)])
    u = jnp.clip(estimate, 1e-3, 1.0 - 1e-3)
    logits = _descend(lambda z: concept_distance(cfg, concept, jax.nn.sigmoid(z), points),
                      jnp.log(u) - jnp.log1p(-u), mask, fit)
    return jnp.where(mask, jax.nn.sigmoid(logits), estimate)


def fit_class(estimate: jax.Array, concept_class: jax.Array, centroid: jax.Array,
              points: jax.Array, fit: FitConfig) -> jax.Array:
    """A class's generic estimate [GENERIC_OUTPUTS] fitted to the points [N, 3]: its origin
    and heading (`CLASS_FITTED`) move, the rest stays."""
    return _descend(lambda e: class_distance(e, concept_class, centroid, points), estimate,
                    jnp.asarray(CLASS_FITTED), fit)
