"""The concept expert's dynamic head (paper §3.2, appendix "Network Architecture"): P_k^t from
the VLA's own features. Adapter(F_VLA) tokens attend, through `depth` cross-attention blocks,
to the structural encoder's object tokens of the episode's first frame and to one token of the
initial estimate P_0 (the structural head's parameters and P_k^0); a 2-layer MLP on the pooled
tokens gives P_k^t as a fraction of the (estimated) joint range. It is supervised by the
simulator's P_k^t during training only."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sage_jax.nn import attention, layers
from sage_jax.nn.layers import Params


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """Width, cross-attention blocks (paper: 5) and heads of the dynamic head, and the weight
    of its supervision in the training loss."""

    dim: int = 64
    depth: int = 2
    heads: int = 4
    weight: float = 1.0

    def __post_init__(self):
        if self.dim % self.heads:
            raise ValueError(f"tracker dim {self.dim} is not divisible by heads {self.heads}")


def init(key: jax.Array, cfg: TrackerConfig, feature_dim: int, token_dim: int,
         estimate_dim: int) -> Params:
    """Parameters for adapted features of width `feature_dim`, object tokens of `token_dim` and
    an initial estimate P_0 of `estimate_dim` numbers."""
    keys = jax.random.split(key, cfg.depth + 4)
    return {"query": layers.linear_init(keys[0], feature_dim, cfg.dim),
            "tokens": layers.linear_init(keys[1], token_dim, cfg.dim),
            "estimate": layers.linear_init(keys[2], estimate_dim, cfg.dim),
            "blocks": [attention.transformer_block_init(k, cfg.dim, context_dim=cfg.dim)
                       for k in keys[4:]],
            "head": layers.mlp_init(keys[3], (cfg.dim, cfg.dim, 1))}


def logit(params: Params, cfg: TrackerConfig, adapted: jax.Array, tokens: jax.Array,
          estimate: jax.Array) -> jax.Array:
    """The logit of P_k^t's fraction of the joint range [] from Adapter(F_VLA) [N, Df] of one
    observation, the object tokens [G, Dt] and the initial estimate P_0 [E]."""
    context = jnp.concatenate([layers.linear(params["tokens"], tokens),
                               layers.linear(params["estimate"], estimate)[None]])
    x = layers.linear(params["query"], adapted)
    for block in params["blocks"]:
        x = attention.transformer_block(block, x, cfg.heads, context=context)
    return layers.mlp(params["head"], jnp.mean(x, axis=0), jax.nn.gelu)[0]


def apply(params: Params, cfg: TrackerConfig, adapted: jax.Array, tokens: jax.Array,
          estimate: jax.Array) -> jax.Array:
    """P_k^t as a fraction of the joint range [] (the sigmoid of `logit`)."""
    return jax.nn.sigmoid(logit(params, cfg, adapted, tokens, estimate))


def tracking_loss(logits: jax.Array, truth: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The supervision and the absolute error (the logged tracking error) of P_k^t fractions
    from the head's logits, averaged over a batch; [N], [N] -> [], [].

    The supervision is the cross-entropy of the true fraction y (clipped to [0, 1]) against
    σ(z), less y's own entropy: the KL of Bernoulli(y) from Bernoulli(σ(z)), 0 at a perfect fit.
    Its gradient in z is σ(z) − y, which a saturated sigmoid does not shrink; a squared error
    of σ(z) has σ'(z) as a factor and stops learning where σ(z) rounds to 0 or 1."""
    y = jnp.clip(truth, 0.0, 1.0)
    entropy = -(jax.scipy.special.xlogy(y, y) + jax.scipy.special.xlogy(1.0 - y, 1.0 - y))
    cross = jax.nn.softplus(logits) - y * logits  # −y·log σ(z) − (1 − y)·log(1 − σ(z))
    err = jax.nn.sigmoid(logits) - truth
    return jnp.mean(cross - entropy), jnp.mean(jnp.abs(err))
