"""Representation alignment (paper §3.3): L_align between Adapter(F_VLA) of the image-patch
tokens and a frozen geometry teacher's features of the same patches.

The teacher is the VGGT stand-in (docs/architecture.md): frozen features of each patch's 3-D
point map, which the ray-cast depth gives exactly. With a pre-trained concept expert, the
frozen encoder is its structural point encoder, each patch's points one group
(`encoder_features`); without one, a fixed random two-layer network (random features of the
point map), drawn from `TEACHER_SEED` so every run aligns to the same teacher.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.nn import layers
from sage_jax.nn import point_encoder as pe
from sage_jax.sim.camera import Camera

TEACHER_SEED = 1234


def patch_point_maps(camera: Camera, depth: jax.Array, patch: int) -> jax.Array:
    """Each patch's 3-D points relative to the camera (0 where a ray hits nothing), from the
    depth along the optical axis; [H, W] -> [H/p · W/p, p² · 3]."""
    dirs = np.asarray(camera.dirs).reshape(camera.height, camera.width, 3)
    along = dirs @ np.asarray(camera.forward)  # cos between each ray and the optical axis
    points = (depth / along)[..., None] * dirs
    h, w = depth.shape
    grid = points.reshape(h // patch, patch, w // patch, patch, 3).swapaxes(1, 2)
    return grid.reshape(-1, patch * patch * 3)


def teacher_init(in_dim: int, dim: int) -> dict:
    """The frozen random-feature encoder's parameters (fixed seed)."""
    return layers.mlp_init(jax.random.PRNGKey(TEACHER_SEED), (in_dim, dim, dim))


def teacher_features(params: dict, point_maps: jax.Array) -> jax.Array:
    """Frozen teacher features of patch point maps; [..., in] -> [..., dim]."""
    return jax.lax.stop_gradient(layers.mlp(params, point_maps, jnp.tanh))


def encoder_features(params: dict, cfg: pe.PointEncoderConfig, camera: Camera,
                     point_maps: jax.Array) -> jax.Array:
    """The frozen structural encoder's tokens of one frame's patches, each patch's points a
    group, in the world frame about the frame's centroid (as the encoder was trained);
    [P, p² · 3] (patch_point_maps) -> [P, D]."""
    world = point_maps.reshape(point_maps.shape[0], -1, 3) + jnp.asarray(camera.origin)
    world = world - jnp.mean(world.reshape(-1, 3), axis=0)
    centres = jnp.mean(world, axis=1)
    return jax.lax.stop_gradient(pe.encode_groups(params, cfg, centres,
                                                  world - centres[:, None, :]))


def adapter_init(key: jax.Array, in_dim: int, out_dim: int) -> dict:
    """Adapter: batch norm, then a 2-layer MLP (paper appendix)."""
    norm, _ = layers.batch_norm_init(in_dim)
    return {"norm": norm, "mlp": layers.mlp_init(key, (in_dim, in_dim, out_dim))}


def adapter(params: dict, features: jax.Array) -> jax.Array:
    """Adapter(F_VLA) of one observation's tokens, normalised with their own statistics (so a
    rollout step and a training batch see the same function); [N, D] -> [N, out]."""
    stats = {"mean": jnp.zeros(features.shape[-1]), "var": jnp.ones(features.shape[-1])}
    normed, _ = layers.batch_norm(params["norm"], stats, features, train=True)
    return layers.mlp(params["mlp"], normed, jax.nn.gelu)
