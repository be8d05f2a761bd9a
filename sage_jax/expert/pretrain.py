"""Pre-train the structural head and concept identification on synthetic instances of the
training categories, then report the paper's reliability metrics on fresh instances of the
training categories and of the held-out ones.

    python -m sage_jax.expert.pretrain --per-category 512 --steps 3000 --out expert_ckpt

Metrics per category: identification accuracy (%) and the mean distance (mm) from the observed
part's points to the part rebuilt from the estimated parameters of its (true) concept.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sage_jax.concepts import library
from sage_jax.expert import dataset, metrics
from sage_jax.expert import structural as st
from sage_jax.nn.point_encoder import PointEncoderConfig


@dataclasses.dataclass(frozen=True)
class PretrainConfig:
    per_category: int = 512
    steps: int = 3000
    batch: int = 64
    learning_rate: float = 1e-3
    seed: int = 0
    eval_per_category: int = 128


def train(cfg: PretrainConfig, model: st.StructuralConfig, data: dict[str, np.ndarray],
          log_every: int = 100) -> dict:
    """Adam on random minibatches of `data`; returns the trained params."""
    key = jax.random.PRNGKey(cfg.seed)
    params = st.init(key, model)
    optimizer = optax.adam(optax.cosine_decay_schedule(cfg.learning_rate, cfg.steps))
    opt_state = optimizer.init(params)
    step = st.train_step(optimizer, model)
    arrays = {k: jnp.asarray(v) for k, v in data.items() if k != "category"}
    n = arrays["points"].shape[0]
    for i in range(cfg.steps):
        idx = jax.random.choice(jax.random.fold_in(key, i), n, (cfg.batch,), replace=False)
        params, opt_state, m = step(params, opt_state, {k: a[idx] for k, a in arrays.items()})
        if log_every and (i + 1) % log_every == 0:
            print(json.dumps({"step": i + 1, **{k: round(float(v), 4) for k, v in m.items()}}),
                  flush=True)
    return params


def _scores(params, model: st.StructuralConfig, concept_id: int, points: jax.Array,
            joint_range: jax.Array) -> tuple[float, float]:
    """Identification accuracy and mean surface distance (m) of clouds [B, N, 3] of one
    concept, its estimate rebuilt with its own blueprint."""
    blueprint = library.get(dataset.CONCEPT_IDS[concept_id])
    logits, estimates, _ = jax.vmap(lambda x: st.apply(params, model, x))(points)
    own = estimates[:, concept_id]
    q = joint_range[:, 0] + own[:, -1] * (joint_range[:, 1] - joint_range[:, 0])
    estimated = jax.vmap(lambda e: st.decode(jnp.int32(concept_id), e))(own)
    distance = jax.vmap(lambda v, qq, x: jnp.mean(metrics.part_surface_distance(
        blueprint, blueprint.unflatten(v), qq, x)))(estimated, q, points)
    return (float(jnp.mean(jnp.argmax(logits, -1) == concept_id)),
            float(jnp.mean(distance)))


def evaluate(params, model: st.StructuralConfig, data: dict[str, np.ndarray]) -> dict:
    """Per category: identification accuracy and mean surface distance (mm), visible rows."""
    out = {}
    for category in sorted(set(data["category"].tolist())):
        rows = (data["category"] == category) & (data["visible"] > 0)
        accuracy, distance = _scores(params, model, int(data["concept"][rows][0]),
                                     jnp.asarray(data["points"][rows]),
                                     jnp.asarray(data["joint_range"][rows]))
        out[category] = {"split": library.CATEGORIES[category].split,
                         "instances": int(rows.sum()), "accuracy_pct": 100.0 * accuracy,
                         "distance_mm": 1000.0 * distance}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-category", type=int, default=512)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--eval-per-category", type=int, default=128)
    parser.add_argument("--paper-size", action="store_true",
                        help="the paper's encoder: 128 groups × 32 points, 12 layers, 6 heads")
    parser.add_argument("--points", type=int, default=dataset.DatasetConfig.num_points,
                        help="points per cloud")
    parser.add_argument("--resolution", type=int, default=dataset.DatasetConfig.resolution,
                        help="camera rays per side (the env's camera_width to match training)")
    parser.add_argument("--out", default="expert_ckpt", help="checkpoint directory")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    jax.config.update("jax_compilation_cache_dir", ".jax_cache")
    cfg = PretrainConfig(per_category=args.per_category, steps=args.steps, batch=args.batch,
                         eval_per_category=args.eval_per_category)
    encoder = (PointEncoderConfig(groups=128, group_size=32, dim=384, depth=12, heads=6)
               if args.paper_size else PointEncoderConfig())
    model = st.StructuralConfig(encoder=encoder)
    clouds = dataset.DatasetConfig(num_points=args.points, resolution=args.resolution)
    data = dataset.generate_split("train", cfg.per_category, seed=cfg.seed, cfg=clouds)
    params = train(cfg, model, data)
    st.save(args.out, cfg.steps, params, model, clouds)
    report = {}
    for split, seed in (("train", cfg.seed + 1), ("test", cfg.seed + 1)):
        report.update(evaluate(params, model, dataset.generate_split(
            split, cfg.eval_per_category, seed=seed, cfg=clouds)))
    for category, row in report.items():
        print(f"{category:>18} ({row['split']}): identification {row['accuracy_pct']:5.1f} % | "
              f"distance {row['distance_mm']:6.2f} mm")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(
            {"config": dataclasses.asdict(cfg), "encoder": dataclasses.asdict(encoder),
             "device": jax.devices()[0].device_kind, "categories": report}, indent=1))


if __name__ == "__main__":
    main()
