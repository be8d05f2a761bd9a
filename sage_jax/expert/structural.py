"""The concept expert's structural head and concept identification (paper §3.2): from the
target part's point cloud at t = 0, the point encoder's tokens are average-pooled and joined by
the cloud's centroid and bounding box; a classifier names the concept (the stand-in for the
VLM's choice), and a 3-layer ReLU MLP estimates, for every concept, its free parameters (each
as a fraction of its range) and P_k^0 (as a fraction of the joint range). The identified
concept's estimate instantiates it: its blueprint rebuilds P_s and the part's geometry from the
parameters."""

from __future__ import annotations

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sage_jax.concepts import library
from sage_jax.expert.dataset import CONCEPT_IDS, MAX_PARAMS, DatasetConfig
from sage_jax.io import checkpoint
from sage_jax.nn import layers
from sage_jax.nn import point_encoder as pe
from sage_jax.nn.layers import Params

NUM_CONCEPTS = len(CONCEPT_IDS)
OUTPUTS = MAX_PARAMS + 1  # the free parameters, then P_k^0
# The cloud's centroid and bounding box enter the heads in decimetres: in metres they are ~20×
# smaller than the layer-normed tokens, and the heads hardly learned the object's pose.
GEOMETRY_SCALE = 10.0


def _ranges() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per concept: lower and upper bounds [C, MAX_PARAMS] of its free parameters (padding:
    [0, 1]) and which entries are real [C, MAX_PARAMS]."""
    lo, hi = np.zeros((NUM_CONCEPTS, MAX_PARAMS)), np.ones((NUM_CONCEPTS, MAX_PARAMS))
    valid = np.zeros((NUM_CONCEPTS, MAX_PARAMS), bool)
    for c, name in enumerate(CONCEPT_IDS):
        bounds = [r for group in library.get(name).param_ranges.values() for r in group.values()]
        for i, (a, b) in enumerate(bounds):
            lo[c, i], hi[c, i], valid[c, i] = a, b, True
    return lo.astype(np.float32), hi.astype(np.float32), valid


PARAM_LO, PARAM_HI, PARAM_VALID = _ranges()


@dataclasses.dataclass(frozen=True)
class StructuralConfig:
    """The encoder's sizes (PointEncoderConfig; the paper's is one config away) and the heads'
    hidden width."""

    encoder: pe.PointEncoderConfig = dataclasses.field(default_factory=pe.PointEncoderConfig)
    hidden: int = 128


def init(key: jax.Array, cfg: StructuralConfig) -> Params:
    k_enc, k_id, k_par = jax.random.split(key, 3)
    d, h = cfg.encoder.dim + 9, cfg.hidden  # pooled tokens, the cloud's centroid and box
    return {"encoder": pe.init(k_enc, cfg.encoder),
            "identify": layers.mlp_init(k_id, (d, h, NUM_CONCEPTS)),
            "estimate": layers.mlp_init(k_par, (d, h, h, NUM_CONCEPTS * OUTPUTS))}


def apply(params: Params, cfg: StructuralConfig, points: jax.Array
          ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Concept logits [C], per-concept estimates in [0, 1] [C, MAX_PARAMS + 1] (free
    parameters, then P_k^0, as fractions of their ranges) and the object tokens [G, D] of one
    cloud [N, 3] (world frame)."""
    centroid = jnp.mean(points, axis=0)
    tokens, _ = pe.apply(params["encoder"], cfg.encoder, points - centroid)
    box = jnp.concatenate([centroid, jnp.min(points, axis=0), jnp.max(points, axis=0)])
    pooled = jnp.concatenate([jnp.mean(tokens, axis=0), GEOMETRY_SCALE * box])
    logits = layers.mlp(params["identify"], pooled, jax.nn.relu)
    raw = layers.mlp(params["estimate"], pooled, jax.nn.relu).reshape(NUM_CONCEPTS, OUTPUTS)
    return logits, jax.nn.sigmoid(raw), tokens


def targets(batch: dict[str, jax.Array]) -> jax.Array:
    """A batch's labels as fractions of their ranges [B, MAX_PARAMS + 1]."""
    lo, hi = jnp.asarray(PARAM_LO)[batch["concept"]], jnp.asarray(PARAM_HI)[batch["concept"]]
    u = jnp.clip((batch["params"] - lo) / jnp.maximum(hi - lo, 1e-9), 0.0, 1.0)
    span = batch["joint_range"][:, 1] - batch["joint_range"][:, 0]
    u_q = (batch["p_k0"] - batch["joint_range"][:, 0]) / span
    return jnp.concatenate([u, u_q[:, None]], axis=1)


def decode(concept: jax.Array, estimate: jax.Array) -> jax.Array:
    """The free parameters [MAX_PARAMS] of `concept` from its estimate [MAX_PARAMS + 1]."""
    lo, hi = jnp.asarray(PARAM_LO)[concept], jnp.asarray(PARAM_HI)[concept]
    return lo + estimate[:MAX_PARAMS] * (hi - lo)


def instantiate(params: Params, cfg: StructuralConfig, concept: int, points: jax.Array
                ) -> tuple[jax.Array, jax.Array]:
    """`concept`'s estimate for a cloud [N, 3] — its free parameters and P_k^0 as fractions
    of their ranges [MAX_PARAMS + 1] (`decode` gives the parameters) — and the object tokens
    [G, D]."""
    _, estimates, tokens = apply(params, cfg, points)
    return estimates[concept], tokens


def loss(params: Params, cfg: StructuralConfig, batch: dict[str, jax.Array]
         ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Cross-entropy of the concept + squared error of the true concept's estimate (its real
    parameters and P_k^0, as fractions of their ranges), over a batch; rows with no visible
    part pixels are left out."""
    logits, estimates, _ = jax.vmap(lambda x: apply(params, cfg, x))(batch["points"])
    concept = batch["concept"]
    keep = (batch["visible"] > 0).astype(jnp.float32)
    n = jnp.maximum(jnp.sum(keep), 1.0)
    ce = optax.softmax_cross_entropy_with_integer_labels(logits, concept)
    own = jnp.take_along_axis(estimates, concept[:, None, None], axis=1)[:, 0]  # [B, OUTPUTS]
    mask = jnp.concatenate([jnp.asarray(PARAM_VALID)[concept],
                            jnp.ones((concept.shape[0], 1), bool)], axis=1)
    sq = jnp.sum(jnp.where(mask, (own - targets(batch)) ** 2, 0.0), axis=1) / jnp.sum(mask, 1)
    id_loss, est_loss = jnp.sum(keep * ce) / n, jnp.sum(keep * sq) / n
    accuracy = jnp.sum(keep * (jnp.argmax(logits, -1) == concept)) / n
    return id_loss + est_loss, {"identification_loss": id_loss, "estimate_loss": est_loss,
                                "accuracy": accuracy}


def train_step(optimizer: optax.GradientTransformation, cfg: StructuralConfig):
    """A jitted step (params, opt_state, batch) -> (params, opt_state, metrics)."""
    @jax.jit
    def step(params, opt_state, batch):
        (_, metrics), grads = jax.value_and_grad(loss, has_aux=True)(params, cfg, batch)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, metrics

    return step


CONFIG_FILE = "expert.json"


def save(directory: str | pathlib.Path, step: int, params: Params, cfg: StructuralConfig,
         data: DatasetConfig) -> pathlib.Path:
    """A pre-trained head: its parameters (a checkpoint) and, beside them, its sizes and the
    clouds it was trained on (`expert.json`)."""
    path = checkpoint.save(directory, step, params, keep=1)
    meta = {"encoder": dataclasses.asdict(cfg.encoder), "hidden": cfg.hidden,
            "dataset": dataclasses.asdict(data), "concepts": list(CONCEPT_IDS)}
    (pathlib.Path(directory) / CONFIG_FILE).write_text(json.dumps(meta, indent=1))
    return path


def load(directory: str | pathlib.Path) -> tuple[Params, StructuralConfig, DatasetConfig]:
    """The pre-trained head `save` wrote: (params, its config, the dataset config); a
    CheckpointError names a missing or mismatched directory."""
    directory = pathlib.Path(directory)
    meta_path = directory / CONFIG_FILE
    if not meta_path.is_file():
        raise checkpoint.CheckpointError(
            f"{directory} is not a concept-expert checkpoint (no {CONFIG_FILE}); write one with "
            "python -m sage_jax.expert.pretrain --out <dir>")
    meta = json.loads(meta_path.read_text())
    if tuple(meta["concepts"]) != CONCEPT_IDS:
        raise checkpoint.CheckpointError(
            f"{meta_path} was trained on concepts {meta['concepts']}, this library has "
            f"{list(CONCEPT_IDS)}")
    cfg = StructuralConfig(encoder=pe.PointEncoderConfig(**meta["encoder"]),
                           hidden=meta["hidden"])
    template = init(jax.random.PRNGKey(0), cfg)
    _, params = checkpoint.load(checkpoint.latest(directory), template)
    return params, cfg, DatasetConfig(**meta["dataset"])
