"""Multi-head self/cross attention and the pre-norm transformer block."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sage_jax.nn.layers import (
    Params,
    layer_norm,
    layer_norm_init,
    linear,
    linear_init,
    mlp,
    mlp_init,
)


def attention_init(key: jax.Array, dim: int, kv_dim: int | None = None) -> Params:
    """Query/key/value/output projections; keys and values may come from a kv_dim stream."""
    kq, kk, kv, ko = jax.random.split(key, 4)
    kv_dim = kv_dim or dim
    return {"q": linear_init(kq, dim, dim), "k": linear_init(kk, kv_dim, dim),
            "v": linear_init(kv, kv_dim, dim), "o": linear_init(ko, dim, dim)}


def attention(params: Params, x: jax.Array, context: jax.Array, num_heads: int,
              mask: jax.Array | None = None) -> jax.Array:
    """Multi-head attention of x over context (x itself for self-attention);
    [N, D], [M, Dkv], mask [N, M] (True = attend) -> [N, D]."""
    n, d = x.shape
    if d % num_heads:
        raise ValueError(f"attention width {d} is not divisible by num_heads={num_heads}")
    h = d // num_heads
    split = lambda t: t.reshape(t.shape[0], num_heads, h).transpose(1, 0, 2)  # [H, T, h]
    q, k, v = (split(linear(params[n_], t)) for n_, t in (("q", x), ("k", context),
                                                           ("v", context)))
    logits = q @ k.transpose(0, 2, 1) / jnp.sqrt(jnp.float32(h))  # [H, N, M]
    if mask is not None:
        logits = jnp.where(mask[None], logits, -1e9)
    out = jax.nn.softmax(logits, axis=-1) @ v  # [H, N, h]
    return linear(params["o"], out.transpose(1, 0, 2).reshape(n, d))


def transformer_block_init(key: jax.Array, dim: int, mlp_ratio: int = 4,
                           context_dim: int | None = None) -> Params:
    """A pre-norm block: self-attention (or cross-attention when context_dim is given) + MLP."""
    ka, km = jax.random.split(key)
    params = {"norm1": layer_norm_init(dim), "attn": attention_init(ka, dim, context_dim),
              "norm2": layer_norm_init(dim), "mlp": mlp_init(km, (dim, mlp_ratio * dim, dim))}
    if context_dim is not None:
        params["norm_context"] = layer_norm_init(context_dim)
    return params


def transformer_block(params: Params, x: jax.Array, num_heads: int,
                      context: jax.Array | None = None,
                      mask: jax.Array | None = None) -> jax.Array:
    """x + Attn(LN(x), ctx) then + MLP(LN(x)); ctx is LN(x) itself unless `context` is given
    (cross-attention); [N, D] (, [M, Dc]) -> [N, D]."""
    y = layer_norm(params["norm1"], x)
    ctx = y if context is None else layer_norm(params["norm_context"], context)
    x = x + attention(params["attn"], y, ctx, num_heads, mask)
    return x + mlp(params["mlp"], layer_norm(params["norm2"], x), jax.nn.gelu)
