"""Pre-train the structural head and concept identification on synthetic instances of the
training categories, then report the paper's reliability metrics on fresh instances of the
training categories and of the held-out ones.

    python -m sage_jax.expert.pretrain --per-category 512 --steps 3000 --out expert_ckpt
    python -m sage_jax.expert.pretrain --evaluate expert_ckpt        # report on a checkpoint

Metrics per category: identification accuracy (%) and the mean distance (mm) from the observed
part's points to the part rebuilt from the estimated parameters of its (true) concept; and the
same for the shared concept class (concepts/classes.py), whose generic part is also rebuilt
from the true generic P_s (the floor of the class's two-box shape).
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

from sage_jax.concepts import classes, library
from sage_jax.expert import dataset, metrics
from sage_jax.expert import structural as st
from sage_jax.nn.point_encoder import PointEncoderConfig


@dataclasses.dataclass(frozen=True)
class PretrainConfig:
    per_category: int = 512
    steps: int = 3000
    batch: int = 64
    learning_rate: float = 1e-3
    warmup_steps: int = 0  # linear from 0 to learning_rate, then the cosine decay
    seed: int = 0
    eval_per_category: int = 128


def learning_rate_schedule(cfg: PretrainConfig) -> optax.Schedule:
    """Cosine decay over `steps`, after a linear warm-up of `warmup_steps` (a deep encoder's)."""
    if not 0 <= cfg.warmup_steps < cfg.steps:
        raise ValueError(f"warmup_steps={cfg.warmup_steps} must lie in [0, steps={cfg.steps})")
    if cfg.warmup_steps == 0:
        return optax.cosine_decay_schedule(cfg.learning_rate, cfg.steps)
    return optax.warmup_cosine_decay_schedule(0.0, cfg.learning_rate, cfg.warmup_steps,
                                              cfg.steps)


def train(cfg: PretrainConfig, model: st.StructuralConfig, data: dict[str, np.ndarray],
          log_every: int = 100) -> dict:
    """Adam on random minibatches of `data`; returns the trained params."""
    if model.concepts != dataset.CONCEPT_IDS:
        raise ValueError(f"the dataset labels concepts as {list(dataset.CONCEPT_IDS)}; the head "
                         f"to train has {list(model.concepts)}")
    key = jax.random.PRNGKey(cfg.seed)
    params = st.init(key, model)
    optimizer = optax.adam(learning_rate_schedule(cfg))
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


def _scores(params, model: st.StructuralConfig, batch: dict[str, jax.Array]) -> dict:
    """Over clouds of one concept [B, N, 3]: concept identification accuracy and the mean
    surface distance (m) of its own blueprint rebuilt from its estimate; class identification
    accuracy and the mean distance of the generic part rebuilt from the true class's estimate,
    and from the true generic P_s (the floor of the class's box shape)."""
    concept = dataset.CONCEPT_IDS[int(batch["concept"][0])]
    concept_id, concept_class = model.concept_index(concept), batch["concept_class"]
    blueprint = library.get(concept)
    points, joint_range = batch["points"], batch["joint_range"]
    out = jax.vmap(lambda x: st.apply(params, model, x))(points)
    own = out.estimates[:, concept_id]
    q = joint_range[:, 0] + own[:, -1] * (joint_range[:, 1] - joint_range[:, 0])
    estimated = jax.vmap(lambda e: st.decode(model, jnp.int32(concept_id), e))(own)
    distance = jax.vmap(lambda v, qq, x: jnp.mean(metrics.part_surface_distance(
        blueprint, blueprint.unflatten(v), qq, x)))(estimated, q, points)
    revolute = concept_class != classes.SLIDE

    def generic_distance(estimate, cls, centroid, is_revolute, x):
        part, u_q = st.decode_generic(estimate, cls, centroid)
        q_class = part.joint_range[0] + u_q * (part.joint_range[1] - part.joint_range[0])
        return jnp.mean(metrics.box_surface_distance(part, is_revolute, q_class, x))

    class_distance = jax.vmap(generic_distance)(
        st.row_of(out.generic, concept_class), concept_class, out.centroid, revolute, points)
    truth = st.generic_labels(batch)
    floor = jax.vmap(lambda part, r, q0, x: jnp.mean(metrics.box_surface_distance(
        part, r, q0, x)))(truth, revolute, batch["p_k0"], points)
    identified = np.asarray(jnp.argmax(out.concept_logits, -1))
    classified = np.asarray(jnp.argmax(out.class_logits, -1))
    share = np.bincount(classified, minlength=st.NUM_CLASSES) / classified.shape[0]
    true_classes = np.asarray(concept_class)
    return {"accuracy_pct": 100.0 * float(np.mean(identified == concept_id)),
            "distance_mm": 1000.0 * float(jnp.mean(distance)),
            "class": "+".join(classes.CLASSES[i] for i in np.unique(true_classes)),
            "classes_predicted": {c: float(f)
                                  for c, f in zip(classes.CLASSES, share, strict=True) if f},
            "class_accuracy_pct": 100.0 * float(np.mean(classified == true_classes)),
            "class_distance_mm": 1000.0 * float(jnp.mean(class_distance)),
            "class_floor_mm": 1000.0 * float(jnp.mean(floor))}


def evaluate(params, model: st.StructuralConfig, data: dict[str, np.ndarray]) -> dict:
    """Per category (visible rows): identification accuracy (%) and mean surface distance
    (mm), of the concept and of the concept class (`_scores`). A category whose concept the
    head does not know (one added to the library after it was trained) is left out."""
    out = {}
    for category in sorted(set(data["category"].tolist())):
        if library.CATEGORIES[category].concept not in model.concepts:
            print(f"{category}: left out, its concept is not in the head's vocabulary")
            continue
        rows = (data["category"] == category) & (data["visible"] > 0)
        batch = {k: jnp.asarray(v[rows]) for k, v in data.items() if k != "category"}
        out[category] = {"split": library.CATEGORIES[category].split,
                         "instances": int(rows.sum()), **_scores(params, model, batch)}
    return out


def split_averages(report: dict) -> dict:
    """Per split: the mean of each figure over its categories."""
    keys = ("accuracy_pct", "distance_mm", "class_accuracy_pct", "class_distance_mm",
            "class_floor_mm")
    return {split: {k: float(np.mean([r[k] for r in report.values() if r["split"] == split]))
                    for k in keys}
            for split in sorted({r["split"] for r in report.values()})}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-category", type=int, default=512)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--learning-rate", type=float, default=PretrainConfig.learning_rate)
    parser.add_argument("--warmup-steps", type=int, default=PretrainConfig.warmup_steps,
                        help="linear learning-rate warm-up before the cosine decay")
    parser.add_argument("--eval-per-category", type=int, default=128)
    parser.add_argument("--paper-size", action="store_true",
                        help="the paper's encoder: 128 groups × 32 points, 12 layers, 6 heads")
    parser.add_argument("--points", type=int, default=dataset.DatasetConfig.num_points,
                        help="points per cloud")
    parser.add_argument("--resolution", type=int, default=dataset.DatasetConfig.resolution,
                        help="camera rays per side (the env's camera_width to match training)")
    parser.add_argument("--out", default="expert_ckpt", help="checkpoint directory")
    parser.add_argument("--evaluate", default=None, metavar="DIR",
                        help="report on the checkpoint in DIR (its own cloud settings) instead "
                             "of training one")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    jax.config.update("jax_compilation_cache_dir", ".jax_cache")
    cfg = PretrainConfig(per_category=args.per_category, steps=args.steps, batch=args.batch,
                         learning_rate=args.learning_rate, warmup_steps=args.warmup_steps,
                         eval_per_category=args.eval_per_category)
    if args.evaluate:
        params, model, clouds = st.load(args.evaluate)
    else:
        encoder = (PointEncoderConfig(groups=128, group_size=32, dim=384, depth=12, heads=6)
                   if args.paper_size else PointEncoderConfig())
        model = st.StructuralConfig(encoder=encoder)
        clouds = dataset.DatasetConfig(num_points=args.points, resolution=args.resolution)
        data = dataset.generate_split("train", cfg.per_category, seed=cfg.seed, cfg=clouds)
        params = train(cfg, model, data)
        st.save(args.out, cfg.steps, params, model, clouds)
    report = {}
    for split in ("train", "test"):  # fresh instances: another seed than training's
        report.update(evaluate(params, model, dataset.generate_split(
            split, cfg.eval_per_category, seed=cfg.seed + 1, cfg=clouds)))
    averages = split_averages(report)
    for name, row in [*report.items(), *((f"{s} average", r) for s, r in averages.items())]:
        print(f"{name:>18}: identification {row['accuracy_pct']:5.1f} % | distance "
              f"{row['distance_mm']:6.2f} mm | class {row.get('class', '(all)')}: "
              f"{row['class_accuracy_pct']:5.1f} %, {row['class_distance_mm']:6.2f} mm "
              f"(true P_s: {row['class_floor_mm']:5.2f} mm)")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(
            {"config": dataclasses.asdict(cfg), "encoder": dataclasses.asdict(model.encoder),
             "dataset": dataclasses.asdict(clouds), "evaluated": args.evaluate,
             "device": jax.devices()[0].device_kind, "categories": report,
             "averages": averages}, indent=1))

if __name__ == "__main__":
    main()
