"""Synthetic concept instances for pre-training the concept expert: per category, random
instances of its concept with a random initial joint state P_k^0, and the target part's point
cloud as the front camera sees it (self-occlusion included, Gaussian sensor noise), labelled
with the concept id, P_s and P_k^0, and with the shared concept class and its generic P_s
(concepts/classes.py), beside the task's instruction for that part. Deterministic per seed."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax import observation, tasks
from sage_jax.concepts import classes, library

# The categories' concepts in a fixed order: the dataset's concept labels index it, and so does
# a newly trained head (StructuralConfig.concepts). A concept no category draws from (a task's
# object only, such as the wardrobe) stays out of the expert's vocabulary.
CONCEPT_IDS = tuple(sorted({c.concept for c in library.CATEGORIES.values()}))
# Free-parameter vectors are zero-padded to the longest concept's.
MAX_PARAMS = max(sum(len(g) for g in library.get(c).param_ranges.values()) for c in CONCEPT_IDS)


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """Points per cloud, camera resolution (rays per side) and sensor noise (m, std)."""

    num_points: int = 2048
    resolution: int = 64
    noise_std: float = 0.002
    chunk: int = 32  # instances rendered per call (the ray caster's memory grows with it)


def _padded(vector: jax.Array) -> jax.Array:
    return jnp.zeros(MAX_PARAMS, vector.dtype).at[:vector.shape[0]].set(vector)


def _instance(env: tasks.ArticulationEnv, cfg: DatasetConfig, key: jax.Array
              ) -> dict[str, jax.Array]:
    """One labelled instance of the env's concept."""
    k_reset, k_q, k_cloud = jax.random.split(key, 3)
    state = env.reset(k_reset)
    p_s = state.info.p_s
    lo, hi = p_s.joint_range[0], p_s.joint_range[1]
    q0 = lo + jax.random.uniform(k_q) * (hi - lo)
    cloud, visible = env.part_point_cloud(env.with_part_position(state, q0), k_cloud,
                                          cfg.num_points, cfg.resolution, cfg.noise_std)
    generic = classes.generic_part(env.blueprint, state.info.params)
    instructions = jnp.asarray(observation.tokenize_all(env.task.instructions))
    return {"instruction": instructions[state.info.target], "concept_class": classes.class_of(p_s),
            **{f"generic_{f.name}": getattr(generic, f.name)
               for f in dataclasses.fields(generic)},
            "points": cloud, "visible": visible, "p_k0": q0,
            "params": _padded(env.blueprint.flatten(state.info.params)),
            "axis_origin": p_s.axis_origin,
            "axis_dir": p_s.axis_dir, "joint_range": p_s.joint_range,
            "revolute": p_s.revolute, "part_pos": p_s.part_pos, "part_quat": p_s.part_quat,
            "part_extents": p_s.part_extents}


def generate(category: str, num: int, seed: int, cfg: DatasetConfig | None = None
             ) -> dict[str, np.ndarray]:
    """`num` labelled instances of `category`: points [num, N, 3], concept [num] (index into
    CONCEPT_IDS), the free parameters [num, MAX_PARAMS] (`Blueprint.flatten` order, zero
    padded), P_s fields, p_k0 [num], concept_class [num] (index into classes.CLASSES), the
    generic P_s fields (generic_<GenericPart field>), instruction [num, L] (the task's, for the
    target part: `observation.tokenize`) and visible [num] (pixels of the part in
    view; where 0, the cloud is meaningless and a consumer drops the row)."""
    if category not in library.CATEGORIES:
        raise KeyError(f"unknown category '{category}'; allowed: {sorted(library.CATEGORIES)}")
    cfg = cfg or DatasetConfig()
    keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed),
                                               sorted(library.CATEGORIES).index(category)), num)
    render = _renderer(category, cfg)
    padded = jnp.concatenate([keys, jnp.repeat(keys[-1:], -num % cfg.chunk, axis=0)])
    chunks = [jax.device_get(render(padded[i:i + cfg.chunk]))
              for i in range(0, padded.shape[0], cfg.chunk)]
    out = {k: np.concatenate([c[k] for c in chunks])[:num] for k in chunks[0]}
    concept = library.CATEGORIES[category].concept
    out["concept"] = np.full(num, CONCEPT_IDS.index(concept), np.int32)
    return out


@functools.cache
def _renderer(category: str, cfg: DatasetConfig):
    """jit(vmap(instance)) over keys [chunk, 2] for `category`'s env (each category's task,
    its opening task, has its name), built once per process and configuration."""
    env = tasks.make(category)
    return jax.jit(jax.vmap(lambda k: _instance(env, cfg, k)))


def generate_split(split: str, per_category: int, seed: int, cfg: DatasetConfig | None = None
                   ) -> dict[str, np.ndarray]:
    """Every category of `split` ('train' or 'test'), `per_category` instances each, stacked
    (a `category` field names each row's)."""
    parts = []
    for category in library.categories(split):
        data = generate(category, per_category, seed, cfg)
        data["category"] = np.full(per_category, category)
        parts.append(data)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
