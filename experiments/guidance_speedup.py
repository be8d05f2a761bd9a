"""Does concept guidance speed up RL from scratch? Choose the guided setting on some tasks, then
test it on others against the sparse baseline, paired by seed.

    python -m experiments.guidance_speedup choose RUN_DIR...
    python -m experiments.guidance_speedup table RUN_DIR... [--threshold 0.4]
    python -m experiments.guidance_speedup figure RUN_DIR... --out DIR
    python -m experiments.guidance_speedup budgets RUN_DIR...
    python -m experiments.guidance_speedup parts RUN_DIR...

Each RUN_DIR is a `train.py` sweep (`sweep.grid=zip`) whose first setting is the sparse
baseline (λ_shape = 0, λ_kcs = 0) and whose later settings are guided; a run of
`sage.reward.success=terminal` (the paper's binary success) is read as a second baseline, and a
sweep with no guided setting as the per-step baseline continued: of two runs of one baseline
the longer is used (table and figure).

`choose` prints the guided setting with the lowest mean env steps to 80 % over every (run,
seed) as `sweep.*` overrides; a seed that never got there counts its whole budget.
`table` prints, per task, the steps to 80 % of each arm and the ratio guided / sparse per seed
with its geometric mean and 95 % interval (t over the log ratios), against the per-step
baseline and against the stronger of the two baselines, and the target's line (that ratio's
mean over the tasks where the stronger baseline reached 80 %). `figure` draws one PNG per task
(`<task>.png`): success against env steps of each arm and of the terminal baseline, the mean
over seeds with a min–max band. `budgets` asks "at least as good at every budget?" of a sweep
whose later settings are compared with its first: the paired difference in success at every
RL iteration that logged success (after any warm-up), at four fractions of the budget and at
its lowest, with 95 % intervals. A seed that did not reach
80 % counts its budget and is marked with ≥ in the table: a sparse seed cut at its budget makes
the ratio an upper bound (the speed-up is at least that), a guided one a lower bound.
`parts` splits the final success of a task with several target parts (storage_furniture) by
part, per member: the mean of each part's last three logged values (`success/<instruction>`),
and each part's env steps to 80 % with how many seeds got there.
`--threshold` moves the 80 % of `choose`, `table` and `parts` to another success level, for a
task whose arms all level off near 80 %, where noise rather than speed decides who crosses it.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

import numpy as np

from sage_jax import tasks
from sage_jax.algos import config, population
from sage_jax.algos.trainer import part_success_key
from sage_jax.io.metrics import MetricsLog, mean_ci95, setting_label, steps_to

THRESHOLD = 0.8


def load(run_dir: pathlib.Path) -> tuple[config.TrainConfig, list[dict]]:
    """A run's config and metric rows, each row's success that of `success_over_parts`."""
    cfg = config.from_mapping(json.loads((run_dir / "config.json").read_text()))
    return cfg, [success_over_parts(r) for r in MetricsLog(run_dir / "metrics.jsonl").read()]


def success_over_parts(row: dict) -> dict:
    """`row` with the success of a several-part task as the mean of its parts' logged
    successes (`success/<instruction>`, as the trainer computes it), so that rows logged
    with the success over all episodes read alike; a row without parts unchanged."""
    parts = [v for k, v in row.items()
             if k.startswith("success/") and v is not None and math.isfinite(v)]
    return {**row, "success": float(np.mean(parts))} if parts else row


def own_rows(cfg: config.TrainConfig, rows: list[dict], member: int) -> list[dict]:
    """Member `member`'s rows of a run (all of them for a single run)."""
    return rows if cfg.sweep.size == 1 else population.member_rows(rows, member)


def member_steps(cfg: config.TrainConfig, rows: list[dict],
                 threshold: float = THRESHOLD) -> list[dict]:
    """Per member: seed, swept values, env steps to `threshold` success (its budget where it
    never got there) and whether it got there."""
    out = []
    for m, (seed, values) in enumerate(cfg.sweep.members(cfg.seed)):
        own = own_rows(cfg, rows, m)
        mine = [r for r in own if r.get("success") is not None]
        if not mine:
            continue
        reached = steps_to(mine, threshold)
        out.append({"seed": seed, "values": values, "reached": reached is not None,
                    "steps": reached if reached is not None else mine[-1]["env_steps"]})
    return out


def is_guided(values: dict) -> bool:
    """A setting with any guidance on (λ_shape or λ_kcs above 0)."""
    return values.get("reward.lambda_shape", 0) > 0 or values.get("sage.lambda_kcs", 0) > 0


def choose(run_dirs: list[pathlib.Path], threshold: float = THRESHOLD
           ) -> tuple[dict, list[tuple[dict, float, int]]]:
    """The guided setting with the lowest mean (censored) steps to `threshold` over every
    run and seed, and every setting's (values, mean steps, count), best first."""
    scores: dict[tuple, list[float]] = {}
    for run_dir in run_dirs:
        cfg, rows = load(run_dir)
        for m in member_steps(cfg, rows, threshold):
            scores.setdefault(tuple(sorted(m["values"].items())), []).append(m["steps"])
    ranked = sorted(((dict(k), float(np.mean(s)), len(s)) for k, s in scores.items()),
                    key=lambda item: item[1])
    guided = [item for item in ranked if is_guided(item[0])]
    if not guided:
        raise SystemExit("no guided setting in these runs: nothing to choose")
    return guided[0][0], ranked


def overrides(values: dict) -> str:
    """The chosen setting as the `sweep.*` overrides of a zip sweep led by the sparse
    baseline: `sweep.reward.lambda_shape=[0,5] ...`."""
    baseline = {"reward.lambda_shape": 0, "sage.lambda_kcs": 0, "reward.sigma": 1,
                "reward.rho": 1}
    return " ".join(f"sweep.{k}=[{baseline.get(k, v):g},{v:g}]" for k, v in values.items())


def ratio_interval(guided: list[float], sparse: list[float]) -> tuple[float, float, float]:
    """Geometric mean of guided / sparse over paired seeds and its 95 % interval (lo, hi)."""
    logs = [math.log(g / s) for g, s in zip(guided, sparse, strict=True)]
    mean, half = mean_ci95(logs)
    half = half if half is not None else float("nan")
    return math.exp(mean), math.exp(mean - half), math.exp(mean + half)


def _cell(members: list[dict]) -> str:
    """Per-seed steps to 80 % in millions, ≥ where cut at the budget."""
    return " / ".join(f"{'' if m['reached'] else '≥'}{m['steps'] / 1e6:.2f}" for m in members)


def stronger(sparse: list[dict], terminal: list[dict] | None) -> tuple[str, list[dict]]:
    """The stronger sparse baseline of a task, its name and members: the one that reached
    80 % on more seeds, then the one with fewer mean steps to it; the per-step one where
    neither reached it (their budgets are not a measure of strength)."""
    def rank(members):
        reached = [m["steps"] for m in members if m["reached"]]
        return -len(reached), np.mean(reached) if reached else 0.0

    if terminal is None or not any(m["reached"] for m in sparse + terminal) or \
            rank(sparse) <= rank(terminal):
        return "per step", sparse
    return "terminal", terminal


def _paired_ratio(arm: list[dict], base: list[dict]) -> tuple[float, float, float]:
    """`ratio_interval` of an arm's steps to 80 % against a baseline's, seed by seed."""
    return ratio_interval([m["steps"] for m in arm], [m["steps"] for m in base])


def _ratio_cell(ratio: tuple[float, float, float]) -> str:
    mean, lo, hi = ratio
    return f"{mean:.2f} ({lo:.2f}–{hi:.2f})"


def _longest(candidates: list[list[dict]]) -> list[dict]:
    """Of several runs of one baseline (the same seeds), the one with the largest budget."""
    return max(candidates, key=lambda members: max(m["steps"] for m in members))


def baselines_and_arms(run_dirs: list[pathlib.Path], threshold: float = THRESHOLD
                       ) -> tuple[dict[str, list[dict]], dict[str, list[dict]], dict]:
    """Per task, the per-step sparse baseline, the terminal one and (seeds, guided members):
    a baseline run on its own (a sweep with no guided setting) replaces the zip's first
    setting where it ran longer, so a sparse baseline can be continued past the guided arm's
    budget; a sweep of guided settings alone is paired with the baseline run beside it."""
    sparse, terminal, guided = {}, {}, {}
    for run_dir in run_dirs:
        cfg, rows = load(run_dir)
        members = member_steps(cfg, rows, threshold)
        if cfg.sage.reward.success == "terminal":
            terminal.setdefault(cfg.task, []).append(members)
            continue
        baseline = [m for m in members if not is_guided(m["values"])]
        arms = [m for m in members if is_guided(m["values"])]
        if baseline:
            sparse.setdefault(cfg.task, []).append(baseline[:cfg.sweep.seeds])
        if arms:
            guided[cfg.task] = (cfg.sweep.seeds, arms)
    return ({t: _longest(c) for t, c in sparse.items()},
            {t: _longest(c) for t, c in terminal.items()}, guided)


def table(run_dirs: list[pathlib.Path], threshold: float = THRESHOLD) -> str:
    """Per task: steps to `threshold` success by arm and seed, the paired ratio guided /
    sparse (per-step success) and guided / the stronger sparse baseline; then the target's
    line: the mean of that last ratio over the tasks where the stronger baseline reached
    `threshold` on any seed."""
    sparse_by_task, terminal, guided = baselines_and_arms(run_dirs, threshold)
    level = f"{threshold * 100:g} %"
    head = ["task", "guided setting", f"sparse (per step) M steps to {level}, by seed",
            "terminal sparse", "guided", "guided / sparse (geo. mean, 95 % CI)",
            "guided / stronger sparse"]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    measurable = []
    for task, (seeds, members) in guided.items():
        sparse = sparse_by_task[task]
        name, base = stronger(sparse, terminal.get(task))
        for start in range(0, len(members), seeds):
            arm = members[start: start + seeds]
            against_base = _paired_ratio(arm, base)
            out.append(f"| {task} | {setting_label(arm[0]['values'])} | {_cell(sparse)} | "
                       f"{_cell(terminal[task]) if task in terminal else '—'} | "
                       f"{_cell(arm)} | {_ratio_cell(_paired_ratio(arm, sparse))} | "
                       f"{_ratio_cell(against_base)} ({name}) |")
            if any(m["reached"] for m in base):
                measurable.append((task, against_base[0]))
    if measurable:
        out.append(f"\nguided / stronger sparse over the {len(measurable)} task(s) where it "
                   f"reached {level} ({', '.join(t for t, _ in measurable)}): mean "
                   f"{np.mean([r for _, r in measurable]):.2f} (target ≤ 0.33)")
    else:
        out.append(f"\nno task where a sparse baseline reached {level}: the ≤ 1/3 target "
                   "has nothing to be measured on")
    return "\n".join(out)


def member_runs(cfg: config.TrainConfig, rows: list[dict]) -> dict[str, list[list[dict]]]:
    """A sweep's rows per setting label (the sparse baseline named as such), one list per
    member."""
    terminal = cfg.sage.reward.success == "terminal"
    groups: dict[str, list[list[dict]]] = {}
    for m, (_, values) in enumerate(cfg.sweep.members(cfg.seed)):
        label = ("sparse, terminal success" if terminal else
                 f"guided: {setting_label(values)}" if is_guided(values) else
                 "sparse, per-step success")
        own = own_rows(cfg, rows, m)
        groups.setdefault(label, []).append(own)
    return groups


def _budget(runs: list[list[dict]]) -> float:
    """The env steps of a group's longest member."""
    return max((rows[-1]["env_steps"] for rows in runs if rows), default=0.0)


def figures(run_dirs: list[pathlib.Path], out: pathlib.Path) -> list[pathlib.Path]:
    """One PNG per task: every arm's success against env steps (plots.compare_runs)."""
    from sage_jax.io import plots

    by_task: dict[str, dict[str, list[list[dict]]]] = {}
    titles: dict[str, str] = {}
    for run_dir in run_dirs:
        cfg, rows = load(run_dir)
        titles[cfg.task] = (f"{cfg.task}: {cfg.algo.name.upper()} " +
                            ("from scratch" if cfg.warmup == "none" else "after the warm-up"))
        groups = by_task.setdefault(cfg.task, {})
        for label, runs in member_runs(cfg, rows).items():
            if label not in groups or _budget(runs) > _budget(groups[label]):
                groups[label] = runs
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for task, groups in by_task.items():
        path = out / f"{task.removeprefix(tasks.URDF_PREFIX).rstrip('/').split('/')[-1]}.png"
        plots.compare_runs(groups, path, titles[task])
        paths.append(path)
    return paths


def rl_success(rows: list[dict]) -> dict[float, float]:
    """A member's success by env steps over its RL iterations (warm-up rows left out)."""
    return {r["env_steps"]: r["success"] for r in rows
            if not r.get("warmup") and r.get("success") is not None and
            math.isfinite(r["success"])}


def budget_deltas(cfg: config.TrainConfig, rows: list[dict]
                  ) -> list[tuple[dict, list[tuple[float, float, float | None]]]]:
    """Per later setting: (values, [(env steps, mean Δ success, 95 % half-width)]) at every
    budget where all of its seeds and the first setting's logged success; Δ = setting − first,
    paired by seed."""
    seeds = cfg.sweep.seeds
    members = list(cfg.sweep.members(cfg.seed))
    curves = [rl_success(own_rows(cfg, rows, m)) for m in range(len(members))]
    first = curves[:seeds]
    out = []
    for start in range(seeds, len(members), seeds):
        arm = curves[start: start + seeds]
        common = sorted(set.intersection(*(set(c) for c in first + arm)))
        deltas = [(t, *mean_ci95([a[t] - b[t] for a, b in zip(arm, first, strict=True)]))
                  for t in common]
        out.append((members[start][1], deltas))
    return out


def _delta_cell(delta: tuple[float, float, float | None]) -> str:
    _, mean, half = delta
    return f"{mean:+.3f}" + (f" ± {half:.3f}" if half is not None else "")


def budgets(run_dirs: list[pathlib.Path], fractions=(0.25, 0.5, 0.75, 1.0)) -> str:
    """Per sweep and later setting: Δ success against the first setting at `fractions` of
    the RL budget, the lowest Δ and where, and at how many budgets the setting is worse
    (the interval's top below 0) out of all logged."""
    head = ["task", "setting (vs the first)",
            *(f"Δ at {f * 100:.0f} % of the RL steps" for f in fractions), "lowest Δ (at M steps)",
            "budgets worse (CI below 0)"]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for run_dir in run_dirs:
        cfg, rows = load(run_dir)
        for values, deltas in budget_deltas(cfg, rows):
            if not deltas:
                continue
            start, end = deltas[0][0], deltas[-1][0]
            at = [min(deltas, key=lambda d, f=f: abs(d[0] - (start + f * (end - start))))
                  for f in fractions]
            low = min(deltas, key=lambda d: d[1])
            worse = sum(1 for _, m, h in deltas if h is not None and m + h < 0)
            out.append(f"| {cfg.task} | {setting_label(values)} | "
                       + " | ".join(_delta_cell(d) for d in at)
                       + f" | {_delta_cell(low)} ({low[0] / 1e6:.2f}) | {worse} of {len(deltas)} |")
    return "\n".join(out)


def part_keys(task: str, rows: list[dict]) -> list[str]:
    """The per-part success keys a run logged (`success/<instruction>`), in the order of the
    task's instructions (a registered task's; else as the rows hold them)."""
    logged = list(dict.fromkeys(k for r in rows for k in r if k.startswith("success/")))
    instructions = tasks.TASKS[task].instructions if task in tasks.TASKS else ()
    order = {part_success_key(text): i for i, text in enumerate(instructions)}
    return sorted(logged, key=lambda k: order.get(k, len(order)))


def _final(rows: list[dict], key: str, tail: int = 3) -> float | None:
    """The mean of `key`'s last `tail` logged RL values (None where it never was)."""
    values = [r[key] for r in rows if not r.get("warmup") and r.get(key) is not None]
    return float(np.mean(values[-tail:])) if values else None


def part_reach(rows: list[dict], key: str, level: float) -> float | None:
    """The env steps of the first RL row whose `key` is >= `level` (None where none is)."""
    return next((r["env_steps"] for r in rows if not r.get("warmup")
                 and r.get(key) is not None and r[key] >= level), None)


def parts(run_dirs: list[pathlib.Path], threshold: float = THRESHOLD) -> str:
    """Per run and member of a task with several target parts: the final success of each part
    and in all, and the M env steps at which each part first reached `threshold`; per arm,
    each part's mean over its seeds with its 95 % half-width, and how many seeds reached it."""
    out = []
    for run_dir in run_dirs:
        cfg, rows = load(run_dir)
        keys = part_keys(cfg.task, rows)
        if not keys:
            continue
        names = [k.removeprefix("success/").replace("_", " ") for k in keys]
        head = ["task", "setting", "seed", *names, "all parts",
                *(f"{n}: M steps to {threshold:g}" for n in names)]
        out += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        by_setting: dict[str, list[list[float | None]]] = {}
        for m, (seed, values) in enumerate(cfg.sweep.members(cfg.seed)):
            own = own_rows(cfg, rows, m)
            finals = [_final(own, k) for k in [*keys, "success"]]
            reach = [part_reach(own, k, threshold) for k in keys]
            label = setting_label(values) if is_guided(values) else "sparse"
            by_setting.setdefault(label, []).append(finals + reach)
            out.append(f"| {cfg.task} | {label} | {seed} | " + " | ".join(
                ["—" if f is None else f"{f:.3f}" for f in finals]
                + ["—" if t is None else f"{t / 1e6:.2f}" for t in reach]) + " |")
        for label, members in by_setting.items():
            cells = []
            for i, column in enumerate(zip(*members, strict=True)):
                logged = [f for f in column if f is not None]
                if i > len(keys):  # a reach column: how many seeds got there
                    cells.append(f"{len(logged)}/{len(column)} seeds")
                    continue
                mean, half = mean_ci95(logged) if logged else (None, None)
                cells.append("—" if mean is None else
                             f"{mean:.3f}" + (f" ± {half:.3f}" if half is not None else ""))
            out.append(f"| {cfg.task} | {label} | mean | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out) if out else "no run logged success per part"


def main(argv: list[str] | None = None) -> None:
    """The command line: `choose`, `table`, `figure`, `budgets` or `parts` over run dirs."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("command", choices=("choose", "table", "figure", "budgets", "parts"))
    parser.add_argument("runs", nargs="+", type=pathlib.Path)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("."),
                        help="figure: the folder for the PNGs")
    parser.add_argument("--threshold", type=float, default=THRESHOLD,
                        help="choose, table, parts: the success the steps are counted to (0–1)")
    args = parser.parse_args(argv)
    if not 0.0 < args.threshold <= 1.0:
        parser.error(f"--threshold {args.threshold}: give a success level in (0, 1]")
    runs = [r for r in args.runs if (r / "config.json").is_file()]
    missing = sorted(set(args.runs) - set(runs))
    if missing:
        print(f"skipped (no config.json): {', '.join(map(str, missing))}", file=sys.stderr)
    if args.command == "choose":
        best, ranked = choose(runs, args.threshold)
        for values, mean, count in ranked:
            print(f"# {setting_label(values)}: mean {mean / 1e6:.2f} M over {count}",
                  file=sys.stderr)
        print(overrides(best))
    elif args.command == "figure":
        for path in figures(runs, args.out):
            print(path)
    elif args.command == "budgets":
        print(budgets(runs))
    elif args.command == "parts":
        print(parts(runs, args.threshold))
    else:
        print(table(runs, args.threshold))


if __name__ == "__main__":
    main()
