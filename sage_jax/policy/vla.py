"""The VLA stand-in (π0 / OpenVLA-OFT are not runnable here): depth + segmentation image
patches, instruction words and the proprio state become tokens; a transformer mixes them;
F_VLA is the token stream after a configurable middle layer (what the concept expert's Adapter
reads); an action head (optionally conditioned on v*, the paper's action expert) gives the
7-D Gaussian and a value head the critic. With no camera, the privileged state is one token."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from sage_jax.nn import attention, layers
from sage_jax.nn.distributions import DiagNormal
from sage_jax.observation import LABEL_NAMES, PAD, VOCABULARY, tokenize_all
from sage_jax.policy.state_policy import normalized_state

NUM_LABELS = len(LABEL_NAMES)


@dataclasses.dataclass(frozen=True)
class VLAConfig:
    """Sizes of the stand-in (small CPU defaults); `feature_layer` picks F_VLA (1-based);
    `detach_value`: the value head reads the pooled tokens through a stop-gradient, so the
    critic's loss does not shape the features the action head reads."""

    dim: int = 64
    depth: int = 2
    heads: int = 4
    patch: int = 8
    feature_layer: int = 1
    instruction_length: int = 8
    condition_on_v_star: bool = False
    detach_value: bool = True
    init_log_std: float = -0.5

    def __post_init__(self):
        if not 1 <= self.feature_layer <= self.depth:
            raise ValueError(f"vla feature_layer must be in [1, depth={self.depth}], got "
                             f"{self.feature_layer}")
        if self.dim % self.heads:
            raise ValueError(f"vla dim {self.dim} is not divisible by heads {self.heads}")


PIXEL_FEATURES = 1 + 2 * NUM_LABELS  # depth, the label one-hot, depth masked by each label


def _patches(depth: jax.Array, seg: jax.Array, patch: int) -> jax.Array:
    """Per-patch features, pixel by pixel (as a ViT embeds RGB-D): the depth, the label one-hot
    and the depth masked by each label, so the embedding reads where in the patch the handle is
    and how far; depth [H, W], seg [H, W] -> [H/p · W/p, p² · PIXEL_FEATURES]."""
    h, w = depth.shape
    onehot = jax.nn.one_hot(seg, NUM_LABELS)
    pixels = jnp.concatenate([depth[..., None], onehot, depth[..., None] * onehot], axis=-1)
    grid = pixels.reshape(h // patch, patch, w // patch, patch, PIXEL_FEATURES).swapaxes(1, 2)
    return grid.reshape((h // patch) * (w // patch), patch * patch * PIXEL_FEATURES)


class VLA:
    """init/apply for one observation (vmap adds the batch). `instructions` are the task's;
    an observation's `instruction` entry (an index into them, 0 when absent) picks one."""

    def __init__(self, config: VLAConfig, instructions: tuple[str, ...],
                 obs_shapes: dict[str, tuple], action_dim: int = 7):
        self.config = config
        self.instruction_tokens = jnp.asarray(tokenize_all(instructions,
                                                           config.instruction_length))
        self.vision = "depth" in obs_shapes
        self.obs_shapes = obs_shapes
        self.action_dim = action_dim
        if self.vision:
            h, w = obs_shapes["depth"]
            if h % config.patch or w % config.patch:
                raise ValueError(f"camera {h}x{w} is not divisible into {config.patch}x"
                                 f"{config.patch} patches (set vla patch or the camera size)")
            self.num_patches = (h // config.patch) * (w // config.patch)
        # The wrist camera's patch tokens follow the front camera's (same resolution).
        self.wrist = "wrist_depth" in obs_shapes
        scene_tokens = self.num_patches * (1 + self.wrist) if self.vision else 1
        self.num_tokens = scene_tokens + config.instruction_length + 1

    def init(self, key: jax.Array) -> dict:
        c = self.config
        keys = iter(jax.random.split(key, 8 + c.depth))
        params = {
            "words": 0.02 * jax.random.normal(next(keys), (len(VOCABULARY), c.dim)),
            "position": 0.02 * jax.random.normal(next(keys), (self.num_tokens, c.dim)),
            "proprio": layers.linear_init(next(keys), self.obs_shapes["proprio"][0], c.dim),
            "blocks": [attention.transformer_block_init(next(keys), c.dim)
                       for _ in range(c.depth)],
            "norm": layers.layer_norm_init(c.dim),
            "action": layers.mlp_init(next(keys), (c.dim + 3 * c.condition_on_v_star, c.dim,
                                                   self.action_dim), final_scale=0.01),
            "value": layers.mlp_init(next(keys), (c.dim, c.dim, 1)),
            "log_std": jnp.full((self.action_dim,), c.init_log_std, jnp.float32),
        }
        if self.vision:
            params["patches"] = layers.linear_init(next(keys), c.patch ** 2 * PIXEL_FEATURES,
                                                    c.dim)
            if self.wrist:
                params["wrist_patches"] = layers.linear_init(
                    next(keys), c.patch ** 2 * PIXEL_FEATURES, c.dim)
        else:
            params["state"] = layers.linear_init(next(keys), self.obs_shapes["privileged"][0],
                                                 c.dim)
        return params

    def features(self, params: dict, obs: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
        """(F_VLA [N, D] after layer `feature_layer`, final tokens [N, D]) for one observation."""
        c = self.config
        state = normalized_state(params, obs)
        n_proprio = self.obs_shapes["proprio"][0]
        scene = (self._scene_tokens(params, obs) if self.vision
                 else layers.linear(params["state"], state[n_proprio:])[None])
        tokens = self.instruction_tokens[obs.get("instruction", 0)]
        words = params["words"][tokens]
        proprio = layers.linear(params["proprio"], state[:n_proprio])[None]
        x = jnp.concatenate([scene, words, proprio]) + params["position"]
        keep = jnp.concatenate([jnp.ones(scene.shape[0], bool), tokens != PAD,
                                jnp.ones(1, bool)])
        mask = jnp.broadcast_to(keep[None, :], (x.shape[0], x.shape[0]))
        f_vla = x
        for i, block in enumerate(params["blocks"]):
            x = attention.transformer_block(block, x, c.heads, mask=mask)
            if i + 1 == c.feature_layer:
                f_vla = x
        return f_vla, layers.layer_norm(params["norm"], x)

    def _scene_tokens(self, params: dict, obs: dict[str, jax.Array]) -> jax.Array:
        """The front camera's patch tokens, then the wrist camera's (own embedding); [P, D]."""
        patch = self.config.patch
        tokens = layers.linear(params["patches"], _patches(obs["depth"], obs["seg"], patch))
        if not self.wrist:
            return tokens
        wrist = _patches(obs["wrist_depth"], obs["wrist_seg"], patch)
        return jnp.concatenate([tokens, layers.linear(params["wrist_patches"], wrist)])

    def apply(self, params: dict, obs: dict[str, jax.Array],
              v_star: jax.Array | None = None) -> tuple[DiagNormal, jax.Array, jax.Array]:
        """Action distribution [A], value [], F_VLA [N, D] for one observation."""
        f_vla, tokens = self.features(params, obs)
        pooled = tokens.mean(axis=0)
        head_in = pooled
        if self.config.condition_on_v_star:
            head_in = jnp.concatenate([pooled, jnp.zeros(3) if v_star is None else v_star])
        mean = layers.mlp(params["action"], head_in, jax.nn.gelu)
        value_in = jax.lax.stop_gradient(pooled) if self.config.detach_value else pooled
        value = layers.mlp(params["value"], value_in, jax.nn.gelu)[0]
        return DiagNormal(mean=mean, log_std=params["log_std"]), value, f_vla
