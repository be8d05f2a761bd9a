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
import functools
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sage_jax.cache import use_compilation_cache
from sage_jax.concepts import classes, library
from sage_jax.expert import dataset, fit, metrics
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


def _p_s_errors(model: st.StructuralConfig, concept: int, estimates: jax.Array,
                batch: dict[str, jax.Array]) -> dict:
    """P_s of the concept rebuilt from its estimates [B, MAX_PARAMS + 1] against the truth:
    mean joint-axis angle (°), distance of the hinge's axis line from the true one (mm; NaN
    for a slide) and part position (mm)."""
    blueprint = library.get(model.concepts[concept])
    p_s = jax.vmap(lambda e: blueprint.structural_params(blueprint.unflatten(
        st.decode(model, jnp.int32(concept), e))))(estimates)
    cos = jnp.abs(jnp.sum(p_s.axis_dir * batch["axis_dir"], axis=-1))
    offset = p_s.axis_origin - batch["axis_origin"]
    along = jnp.sum(offset * batch["axis_dir"], axis=-1, keepdims=True) * batch["axis_dir"]
    line = jnp.linalg.norm(offset - along, axis=-1)
    revolute = np.asarray(batch["revolute"])
    return {"axis_error_deg": float(jnp.mean(jnp.degrees(jnp.arccos(jnp.clip(cos, 0.0, 1.0))))),
            "axis_offset_mm": (1000.0 * float(np.mean(np.asarray(line)[revolute]))
                               if revolute.any() else float("nan")),
            "part_position_mm": 1000.0 * float(jnp.mean(jnp.linalg.norm(
                p_s.part_pos - batch["part_pos"], axis=-1)))}


def _two_sided(model: st.StructuralConfig, concept: int, estimate: jax.Array,
               true_params: jax.Array, true_q: jax.Array, key: jax.Array) -> jax.Array:
    """The symmetric surface distance (m; `metrics.two_sided_distance`, the mean of its two
    directions) between the concept's part rebuilt from an estimate [MAX_PARAMS + 1] and the
    instance's true part (its free parameters [MAX_PARAMS] and P_k^0 []); []."""
    blueprint, rebuilt, q = fit.rebuild(model, concept, estimate)
    to_rebuilt, to_truth = metrics.two_sided_distance(
        key, blueprint, rebuilt, q, blueprint.unflatten(true_params), true_q)
    return 0.5 * (to_rebuilt + to_truth)


def _scores(params, model: st.StructuralConfig, batch: dict[str, jax.Array],
            fit_cfg: fit.FitConfig | None) -> dict:
    """Over clouds of one concept [B, N, 3]: concept identification accuracy, the mean surface
    distance (mm) from the points to its own blueprint rebuilt from its estimate, the two-sided
    distance of that part to the true one (`_two_sided`) and its P_s's errors; class
    identification accuracy and the mean distance of the generic part rebuilt from the true
    class's estimate, and from the true generic P_s. With `fit_cfg`, the distances and errors
    again (`fit_*`) after fitting both to the points."""
    concept_id = model.concept_index(dataset.CONCEPT_IDS[int(batch["concept"][0])])
    points, concept_class = batch["points"], batch["concept_class"]
    out = jax.vmap(lambda x, i: st.apply(params, model, x, i))(points, batch["instruction"])
    own = out.estimates[:, concept_id]
    generic = st.row_of(out.generic, concept_class)
    distance = jax.jit(jax.vmap(functools.partial(fit.concept_distance, model, concept_id)))
    two_sided = jax.jit(jax.vmap(functools.partial(_two_sided, model, concept_id)))
    surface_keys = jax.random.split(jax.random.PRNGKey(0), points.shape[0])
    generic_distance = jax.jit(jax.vmap(fit.class_distance))
    truth = st.generic_labels(batch)
    floor = jax.vmap(lambda part, r, q0, x: jnp.mean(metrics.box_surface_distance(
        part, r, q0, x)))(truth, concept_class != classes.SLIDE, batch["p_k0"], points)
    identified = np.asarray(jnp.argmax(out.concept_logits, -1))
    classified = np.asarray(jnp.argmax(out.class_logits, -1))
    share = np.bincount(classified, minlength=st.NUM_CLASSES) / classified.shape[0]
    true_classes = np.asarray(concept_class)
    mm = lambda d: 1000.0 * float(jnp.mean(d))  # noqa: E731
    scores = {"accuracy_pct": 100.0 * float(np.mean(identified == concept_id)),
              "distance_mm": mm(distance(own, points)),
              "two_sided_mm": mm(two_sided(own, batch["params"], batch["p_k0"], surface_keys)),
              **_p_s_errors(model, concept_id, own, batch),
              "class": "+".join(classes.CLASSES[i] for i in np.unique(true_classes)),
              "classes_predicted": {c: float(f)
                                    for c, f in zip(classes.CLASSES, share, strict=True) if f},
              "class_accuracy_pct": 100.0 * float(np.mean(classified == true_classes)),
              "class_distance_mm": mm(generic_distance(generic, concept_class, out.centroid,
                                                       points)),
              "class_floor_mm": mm(floor)}
    if fit_cfg is None:
        return scores
    fitted = jax.jit(jax.vmap(lambda e, x: fit.fit_concept(model, concept_id, e, x, fit_cfg))
                     )(own, points)
    fitted_generic = jax.jit(jax.vmap(functools.partial(fit.fit_class, fit=fit_cfg)))(
        generic, concept_class, out.centroid, points)
    return {**scores, "fit_distance_mm": mm(distance(fitted, points)),
            "fit_two_sided_mm": mm(two_sided(fitted, batch["params"], batch["p_k0"],
                                             surface_keys)),
            **{f"fit_{k}": v for k, v in _p_s_errors(model, concept_id, fitted, batch).items()},
            "fit_class_distance_mm": mm(generic_distance(fitted_generic, concept_class,
                                                         out.centroid, points))}


def evaluate(params, model: st.StructuralConfig, data: dict[str, np.ndarray],
             fit_cfg: fit.FitConfig | None = None) -> dict:
    """Per category (visible rows): identification accuracy (%) and mean surface distance
    (mm), of the concept and of the concept class, and the concept's P_s errors (`_scores`;
    with `fit_cfg`, also after fitting the instances to the points). A category whose concept
    the head does not know (one added to the library after it was trained) is left out."""
    out = {}
    for category in sorted(set(data["category"].tolist())):
        if library.CATEGORIES[category].concept not in model.concepts:
            print(f"{category}: left out, its concept is not in the head's vocabulary")
            continue
        rows = (data["category"] == category) & (data["visible"] > 0)
        batch = {k: jnp.asarray(v[rows]) for k, v in data.items() if k != "category"}
        out[category] = {"split": library.CATEGORIES[category].split,
                         "instances": int(rows.sum()), **_scores(params, model, batch, fit_cfg)}
    return out


def _mean(values: list[float]) -> float:
    """The mean of the figures that are not NaN; NaN where none is."""
    values = np.asarray(values, float)
    kept = values[~np.isnan(values)]
    return float(np.mean(kept)) if kept.size else float("nan")


def split_averages(report: dict) -> dict:
    """Per split: the mean of each figure over its categories (of the hinged ones for
    `axis_offset_mm`, NaN for a slide)."""
    figures = [k for k, v in next(iter(report.values())).items() if isinstance(v, float)]
    return {split: {k: _mean([r[k] for r in report.values() if r["split"] == split])
                    for k in figures}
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
    parser.add_argument("--points-only", action="store_true",
                        help="identify the concept from the points alone, not the instruction")
    parser.add_argument("--class-reads-instruction", action="store_true",
                        help="the concept-class head reads the instruction beside the points")
    parser.add_argument("--points", type=int, default=dataset.DatasetConfig.num_points,
                        help="points per cloud")
    parser.add_argument("--resolution", type=int, default=dataset.DatasetConfig.resolution,
                        help="camera rays per side (the env's camera_width to match training)")
    parser.add_argument("--out", default="expert_ckpt", help="checkpoint directory")
    parser.add_argument("--evaluate", default=None, metavar="DIR",
                        help="report on the checkpoint in DIR (its own cloud settings) instead "
                             "of training one")
    parser.add_argument("--fit-steps", type=int, default=fit.FitConfig.steps,
                        help="also report the instances fitted to the points in this many Adam "
                             "steps (0: the head's estimates alone)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    use_compilation_cache()
    cfg = PretrainConfig(per_category=args.per_category, steps=args.steps, batch=args.batch,
                         learning_rate=args.learning_rate, warmup_steps=args.warmup_steps,
                         eval_per_category=args.eval_per_category)
    if args.evaluate:
        params, model, clouds = st.load(args.evaluate)
    else:
        encoder = (PointEncoderConfig(groups=128, group_size=32, dim=384, depth=12, heads=6)
                   if args.paper_size else PointEncoderConfig())
        model = st.StructuralConfig(encoder=encoder, instruction=not args.points_only,
                                    class_instruction=args.class_reads_instruction)
        clouds = dataset.DatasetConfig(num_points=args.points, resolution=args.resolution)
        data = dataset.generate_split("train", cfg.per_category, seed=cfg.seed, cfg=clouds)
        params = train(cfg, model, data)
        st.save(args.out, cfg.steps, params, model, clouds)
    report = {}
    for split in ("train", "test"):  # fresh instances: another seed than training's
        report.update(evaluate(params, model, dataset.generate_split(
            split, cfg.eval_per_category, seed=cfg.seed + 1, cfg=clouds),
            fit.FitConfig(steps=args.fit_steps) if args.fit_steps else None))
    averages = split_averages(report)
    for name, row in [*report.items(), *((f"{s} average", r) for s, r in averages.items())]:
        print(f"{name:>18}: identification {row['accuracy_pct']:5.1f} % | distance "
              f"{row['distance_mm']:6.2f} mm | class {row.get('class', '(all)')}: "
              f"{row['class_accuracy_pct']:5.1f} %, {row['class_distance_mm']:6.2f} mm "
              f"(true P_s: {row['class_floor_mm']:5.2f} mm)")
        print(f"{'two-sided':>18}: head {row['two_sided_mm']:6.2f} mm"
              + (f" | fitted {row['fit_two_sided_mm']:6.2f} mm" if "fit_two_sided_mm" in row
                 else ""))
        if "fit_distance_mm" in row:
            print(f"{'fitted':>18}: distance {row['fit_distance_mm']:6.2f} mm | class "
                  f"{row['fit_class_distance_mm']:6.2f} mm | P_s errors, head → fitted: axis "
                  f"{row['axis_error_deg']:.2f}° → {row['fit_axis_error_deg']:.2f}°, hinge "
                  f"line {row['axis_offset_mm']:.1f} → {row['fit_axis_offset_mm']:.1f} mm, "
                  f"part {row['part_position_mm']:.1f} → {row['fit_part_position_mm']:.1f} mm")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(
            {"config": dataclasses.asdict(cfg), "encoder": dataclasses.asdict(model.encoder),
             "dataset": dataclasses.asdict(clouds), "evaluated": args.evaluate,
             "fit_steps": args.fit_steps,
             "device": jax.devices()[0].device_kind, "categories": report,
             "averages": averages}, indent=1))

if __name__ == "__main__":
    main()
