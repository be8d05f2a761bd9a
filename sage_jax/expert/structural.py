"""The concept expert's structural head and concept identification (paper §3.2): from the
target part's point cloud at t = 0, the point encoder's tokens are average-pooled and joined by
the cloud's centroid and bounding box; a classifier names the concept from them and the task's
instruction (the stand-in for the VLM's choice, which sees the image and the prompt), and a
3-layer ReLU MLP estimates, for every concept, its free parameters (each as a fraction of its
range) and P_k^0 (as a fraction of the joint range). The identified concept's estimate
instantiates it: its blueprint rebuilds P_s and the part's geometry from the parameters.

Beside them, a second classifier names the shared concept class (concepts/classes.py: slide,
vertical or horizontal hinge) from the points alone, and a second MLP estimates each class's
generic P_s and P_k^0, so that a category whose own concept was never trained on is still
identified and instantiated as a class it shares with the training categories."""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sage_jax import observation
from sage_jax.concepts import classes, library
from sage_jax.concepts.classes import GenericPart
from sage_jax.expert.dataset import CONCEPT_IDS, MAX_PARAMS, DatasetConfig
from sage_jax.io import checkpoint
from sage_jax.nn import layers
from sage_jax.nn import point_encoder as pe
from sage_jax.nn.layers import Params
from sage_jax.types import PyTreeNode

# What pre-training fits (the training categories' concepts); the others' estimates are
# untrained, and a held-out category is instantiated only as its concept class.
TRAINED_CONCEPTS = tuple(sorted({library.CATEGORIES[c].concept
                                 for c in library.categories(library.TRAIN)}))
OUTPUTS = MAX_PARAMS + 1  # the free parameters, then P_k^0
# The cloud's centroid and bounding box enter the heads in decimetres, the scale of the
# layer-normed tokens they are read beside.
GEOMETRY_SCALE = 10.0
NUM_CLASSES = len(classes.CLASSES)
WORD_DIM = 32  # the instruction's word embeddings, averaged, beside the pooled tokens
# A class's generic P_s relative to the cloud's centroid: joint origin [3], heading (cos, sin),
# axis [3], body and handle boxes (centres [2, 3], half extents [2, 3]), joint range [2], then
# P_k^0 as a fraction of the range. Lengths in decimetres (GEOMETRY_SCALE), angles in radians.
GENERIC_OUTPUTS = 3 + 2 + 3 + 6 + 6 + 2 + 1
# Joint ranges in the estimate's units: a slide's in decimetres, a hinge's in radians.
RANGE_UNIT = np.array([GEOMETRY_SCALE if c == "slide" else 1.0 for c in classes.CLASSES],
                      np.float32)


@functools.cache
def param_bounds(concepts: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per concept of a head's vocabulary: lower and upper bounds [C, MAX_PARAMS] of its free
    parameters (padding: [0, 1]) and which entries are real [C, MAX_PARAMS]."""
    lo, hi = np.zeros((len(concepts), MAX_PARAMS)), np.ones((len(concepts), MAX_PARAMS))
    valid = np.zeros((len(concepts), MAX_PARAMS), bool)
    for c, name in enumerate(concepts):
        bounds = [r for group in library.get(name).param_ranges.values() for r in group.values()]
        for i, (a, b) in enumerate(bounds):
            lo[c, i], hi[c, i], valid[c, i] = a, b, True
    return lo.astype(np.float32), hi.astype(np.float32), valid


@dataclasses.dataclass(frozen=True)
class StructuralConfig:
    """The encoder's sizes (PointEncoderConfig; the paper's is one config away), the heads'
    hidden width and the concepts they identify and estimate (a concept label is an index
    into `concepts`; a head trained on an earlier library keeps that library's), and whether
    identification (`instruction`) and the class head (`class_instruction`) also read the
    instruction (a saved head without these keys reads the points alone)."""

    encoder: pe.PointEncoderConfig = dataclasses.field(default_factory=pe.PointEncoderConfig)
    hidden: int = 128
    concepts: tuple[str, ...] = CONCEPT_IDS
    instruction: bool = True
    class_instruction: bool = False

    def concept_index(self, concept: str) -> int:
        """`concept`'s index into this head's vocabulary; a ValueError names the known ones."""
        if concept not in self.concepts:
            raise ValueError(f"the structural head does not know the concept '{concept}'; it "
                             f"knows {list(self.concepts)}")
        return self.concepts.index(concept)


def init(key: jax.Array, cfg: StructuralConfig) -> Params:
    k_enc, k_id, k_par, k_cls, k_gen, k_word = jax.random.split(key, 6)
    d, h = cfg.encoder.dim + 9, cfg.hidden  # pooled tokens, the cloud's centroid and box
    num = len(cfg.concepts)
    params = {"encoder": pe.init(k_enc, cfg.encoder),
              "identify": layers.mlp_init(k_id, (d + cfg.instruction * WORD_DIM, h, num)),
              "estimate": layers.mlp_init(k_par, (d, h, h, num * OUTPUTS)),
              "classify": layers.mlp_init(k_cls,
                                          (d + cfg.class_instruction * WORD_DIM, h, NUM_CLASSES)),
              "estimate_generic": layers.mlp_init(k_gen,
                                                  (d, h, h, NUM_CLASSES * GENERIC_OUTPUTS))}
    if cfg.instruction or cfg.class_instruction:
        params["words"] = 0.02 * jax.random.normal(k_word, (len(observation.VOCABULARY), WORD_DIM))
    return params


class HeadOutput(PyTreeNode):
    """The structural head on one cloud: concept logits [C], per-concept estimates in [0, 1]
    [C, MAX_PARAMS + 1] (free parameters, then P_k^0, as fractions of their ranges), class
    logits [K], per-class generic estimates [K, GENERIC_OUTPUTS] (`decode_generic`), the
    cloud's centroid [3] and the object tokens [G, D]. `concept_logits` (`class_logits`) is
    None where that head reads the instruction too and none was given."""

    concept_logits: jax.Array | None
    estimates: jax.Array
    class_logits: jax.Array | None
    generic: jax.Array
    centroid: jax.Array
    tokens: jax.Array


def _words_mean(params: Params, instruction: jax.Array) -> jax.Array:
    """The mean embedding [WORD_DIM] of an instruction's words (token ids [L], PAD left out)."""
    real = (instruction != observation.PAD)[:, None]
    return jnp.sum(params["words"][instruction] * real, 0) / jnp.maximum(jnp.sum(real), 1)


def _logits(params: Params, head: str, pooled: jax.Array, reads: bool,
            instruction: jax.Array | None) -> jax.Array | None:
    """A classifier's logits from the pooled features [D] and, where it `reads` it, the mean
    of the instruction's words (None where it reads one and none was given)."""
    if not reads:
        return layers.mlp(params[head], pooled, jax.nn.relu)
    if instruction is None:
        return None
    return layers.mlp(params[head], jnp.concatenate([pooled, _words_mean(params, instruction)]),
                      jax.nn.relu)


def apply(params: Params, cfg: StructuralConfig, points: jax.Array,
          instruction: jax.Array | None = None) -> HeadOutput:
    """The structural head on one cloud [N, 3] (world frame) and the task's instruction (token
    ids [L], `observation.tokenize`; read only where `cfg.instruction` or
    `cfg.class_instruction`)."""
    centroid = jnp.mean(points, axis=0)
    tokens, _ = pe.apply(params["encoder"], cfg.encoder, points - centroid)
    box = jnp.concatenate([centroid, jnp.min(points, axis=0), jnp.max(points, axis=0)])
    pooled = jnp.concatenate([jnp.mean(tokens, axis=0), GEOMETRY_SCALE * box])
    raw = layers.mlp(params["estimate"], pooled, jax.nn.relu).reshape(len(cfg.concepts),
                                                                       OUTPUTS)
    generic = layers.mlp(params["estimate_generic"], pooled, jax.nn.relu)
    return HeadOutput(concept_logits=_logits(params, "identify", pooled, cfg.instruction,
                                             instruction),
                      estimates=jax.nn.sigmoid(raw),
                      class_logits=_logits(params, "classify", pooled, cfg.class_instruction,
                                           instruction),
                      generic=generic.reshape(NUM_CLASSES, GENERIC_OUTPUTS),
                      centroid=centroid, tokens=tokens)


def encode_generic(part: GenericPart, concept_class: jax.Array, centroid: jax.Array,
                   q0_fraction: jax.Array) -> jax.Array:
    """A class's generic P_s and P_k^0 (a fraction of the range) as the head estimates them,
    relative to the cloud's centroid [3]; [GENERIC_OUTPUTS]."""
    s = GEOMETRY_SCALE
    return jnp.concatenate([
        s * (part.origin - centroid), jnp.stack([jnp.cos(part.yaw), jnp.sin(part.yaw)]),
        part.axis, s * part.box_center.reshape(-1), s * part.box_half.reshape(-1),
        jnp.asarray(RANGE_UNIT)[concept_class] * part.joint_range, q0_fraction[None]])


def decode_generic(estimate: jax.Array, concept_class: jax.Array, centroid: jax.Array
                   ) -> tuple[GenericPart, jax.Array]:
    """The inverse of `encode_generic` (the axis normalised, the box sizes kept positive):
    the generic part and P_k^0 as a fraction of its range []."""
    s = GEOMETRY_SCALE
    axis = estimate[5:8]
    part = GenericPart(
        origin=centroid + estimate[0:3] / s, yaw=jnp.arctan2(estimate[4], estimate[3]),
        axis=axis / jnp.maximum(jnp.linalg.norm(axis), 1e-6),
        box_center=estimate[8:14].reshape(2, 3) / s,
        box_half=jnp.abs(estimate[14:20]).reshape(2, 3) / s,
        joint_range=estimate[20:22] / jnp.asarray(RANGE_UNIT)[concept_class])
    return part, estimate[22]


def q0_fractions(batch: dict[str, jax.Array]) -> jax.Array:
    """A batch's P_k^0 as fractions of its joint ranges [B]."""
    lo, hi = batch["joint_range"][:, 0], batch["joint_range"][:, 1]
    return (batch["p_k0"] - lo) / (hi - lo)


def generic_labels(batch: dict[str, jax.Array]) -> GenericPart:
    """A batch's true generic P_s (the dataset's generic_* fields), [B, ...]."""
    return GenericPart(**{f.name: batch[f"generic_{f.name}"]
                          for f in dataclasses.fields(GenericPart)})


def generic_targets(batch: dict[str, jax.Array]) -> jax.Array:
    """A batch's generic labels as the head estimates them [B, GENERIC_OUTPUTS]."""
    centroid = jnp.mean(batch["points"], axis=1)
    return jax.vmap(encode_generic)(generic_labels(batch), batch["concept_class"], centroid,
                                    q0_fractions(batch))


def targets(cfg: StructuralConfig, batch: dict[str, jax.Array]) -> jax.Array:
    """A batch's labels (concepts: indices into `cfg.concepts`) as fractions of their ranges
    [B, MAX_PARAMS + 1]."""
    lo, hi, _ = param_bounds(cfg.concepts)
    lo, hi = jnp.asarray(lo)[batch["concept"]], jnp.asarray(hi)[batch["concept"]]
    u = jnp.clip((batch["params"] - lo) / jnp.maximum(hi - lo, 1e-9), 0.0, 1.0)
    return jnp.concatenate([u, q0_fractions(batch)[:, None]], axis=1)


def decode(cfg: StructuralConfig, concept: jax.Array, estimate: jax.Array) -> jax.Array:
    """The free parameters [MAX_PARAMS] of `concept` (an index into `cfg.concepts`) from its
    estimate [MAX_PARAMS + 1]."""
    lo, hi, _ = param_bounds(cfg.concepts)
    lo, hi = jnp.asarray(lo)[concept], jnp.asarray(hi)[concept]
    return lo + estimate[:MAX_PARAMS] * (hi - lo)


def loss(params: Params, cfg: StructuralConfig, batch: dict[str, jax.Array]
         ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Cross-entropy of the concept and of its class + squared error of the true concept's
    estimate (its real parameters and P_k^0, as fractions of their ranges) and of the true
    class's generic estimate, over a batch; rows with no visible part pixels are left out."""
    out = jax.vmap(lambda x, i: apply(params, cfg, x, i))(batch["points"], batch["instruction"])
    concept, concept_class = batch["concept"], batch["concept_class"]
    keep = (batch["visible"] > 0).astype(jnp.float32)
    n = jnp.maximum(jnp.sum(keep), 1.0)
    mean = lambda x: jnp.sum(keep * x) / n  # noqa: E731
    own = row_of(out.estimates, concept)  # [B, OUTPUTS]
    mask = jnp.concatenate([jnp.asarray(param_bounds(cfg.concepts)[2])[concept],
                            jnp.ones((concept.shape[0], 1), bool)], axis=1)
    sq = jnp.sum(jnp.where(mask, (own - targets(cfg, batch)) ** 2, 0.0), axis=1) / jnp.sum(
        mask, 1)
    generic_sq = jnp.mean((row_of(out.generic, concept_class) - generic_targets(batch)) ** 2, 1)
    terms = {
        "identification_loss": mean(optax.softmax_cross_entropy_with_integer_labels(
            out.concept_logits, concept)),
        "estimate_loss": mean(sq),
        "class_loss": mean(optax.softmax_cross_entropy_with_integer_labels(
            out.class_logits, concept_class)),
        "generic_loss": mean(generic_sq)}
    return sum(terms.values()), {
        **terms, "accuracy": mean(jnp.argmax(out.concept_logits, -1) == concept),
        "class_accuracy": mean(jnp.argmax(out.class_logits, -1) == concept_class)}


def row_of(per_label: jax.Array, label: jax.Array) -> jax.Array:
    """Each row's entry for its own label: [B, L, F], [B] -> [B, F]."""
    return jnp.take_along_axis(per_label, label[:, None, None], axis=1)[:, 0]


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
            "dataset": dataclasses.asdict(data), "concepts": list(cfg.concepts),
            "instruction": cfg.instruction, "class_instruction": cfg.class_instruction}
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
    unknown = sorted(set(meta["concepts"]) - set(CONCEPT_IDS))
    if unknown:
        raise checkpoint.CheckpointError(
            f"{meta_path} was trained on concepts {unknown} that this library does not have "
            f"(it has {list(CONCEPT_IDS)})")
    cfg = StructuralConfig(encoder=pe.PointEncoderConfig(**meta["encoder"]),
                           hidden=meta["hidden"], concepts=tuple(meta["concepts"]),
                           instruction=meta.get("instruction", False),
                           class_instruction=meta.get("class_instruction", False))
    template = init(jax.random.PRNGKey(0), cfg)
    path = checkpoint.newest_good(directory)[0]
    saved_words = _saved_vocabulary(path, template)
    if saved_words is not None:
        template["words"] = template["words"][:saved_words]
    _, params = checkpoint.load(path, template)
    if saved_words is not None:
        params["words"] = _grown_words(params["words"])
    return params, cfg, DatasetConfig(**meta["dataset"])


def _saved_vocabulary(path: pathlib.Path, template: Params) -> int | None:
    """How many words the checkpoint's word table holds (None without one)."""
    if "words" not in template:
        return None
    paths = [p for p, _ in jax.tree_util.tree_flatten_with_path(template)[0]]
    index = paths.index((jax.tree_util.DictKey("words"),))
    return int(checkpoint.read(path)[1][index].shape[0])


def _grown_words(words: jax.Array) -> jax.Array:
    """A word table [V', WORD_DIM] saved with an earlier, shorter vocabulary, grown to the
    current one with zero rows: the vocabulary only grows at its end, and words added after
    training never occurred in it; [len(VOCABULARY), WORD_DIM]."""
    missing = len(observation.VOCABULARY) - words.shape[0]
    return jnp.concatenate([words, jnp.zeros((missing, words.shape[1]), words.dtype)])
