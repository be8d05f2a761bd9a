"""A sweep trained as one population (the PureJaxRL pattern): member m of `cfg.sweep` is the
ordinary run `config.member_config(cfg, m)` (its seed, its swept values, num_envs / members
envs), with its own parameters, optimiser state, state statistics, RNG and envs. Every member
shares one trainer (`trainers.make`); the population's iteration is that trainer's iteration
`vmap`ped over a leading member axis [M, ...] of the runner state (an offline algorithm's
dataset shared, not mapped), and the swept values are data in each member's
`RunnerState.hyper`, so one compiled program serves the whole grid. With a mesh the member
axis is split over its devices."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sage_jax.algos import distributed, trainers
from sage_jax.algos.config import TrainConfig, hyper_of, hyper_value, member_config
from sage_jax.algos.trainer import RunnerState
from sage_jax.io.metrics import acted_alone, mean_ci95, setting_label, steps_to, value_text


class Population:
    """The members of `cfg.sweep` side by side: `keys` [M, 2] (PRNGKey of each member's
    seed), `hyper` {key: [M]}, and the trainer's init / iteration / sft_iteration / start_rl
    over the member axis."""

    def __init__(self, cfg: TrainConfig, mesh=None):
        self.cfg = cfg
        self.members = cfg.sweep.members(cfg.seed)
        self.size = len(self.members)
        self.mesh = mesh
        if mesh is not None and self.size % mesh.devices.size:
            raise ValueError(f"the sweep's {self.size} members must split evenly over the "
                             f"{mesh.devices.size} devices")
        self.trainer = trainers.make(member_config(cfg, 0))  # shapes and programs shared
        expert = getattr(self.trainer, "concept_expert", None)
        for _, values in self.members if expert else ():
            if "sage.params" in values:  # the arms are one program: each checked here
                expert.check(values["sage.params"])
        base = hyper_of(cfg)
        self.hyper = {k: jnp.asarray([hyper_value(k, values[k]) if k in values else base[k]
                                      for _, values in self.members], jnp.float32)
                      for k in base}
        self.keys = jnp.stack([jax.random.PRNGKey(seed) for seed, _ in self.members])

    def init(self, keys: jax.Array) -> RunnerState:
        """Every member's fresh runner, one per key [M, 2], with its swept values."""
        return jax.vmap(self.trainer.init)(keys, self.hyper)

    @property
    def inputs(self) -> tuple:
        """The iteration's arguments beside the runner, shared by every member (an offline
        algorithm's dataset)."""
        return self.trainer.inputs

    def iteration(self, runner: RunnerState, *inputs) -> tuple[RunnerState,
                                                                dict[str, jax.Array]]:
        """One iteration of every member; metrics {name: [M]}."""
        axes = (0, *(None for _ in inputs))
        return jax.vmap(self.trainer.iteration, in_axes=axes)(runner, *inputs)

    def sft_iteration(self, runner: RunnerState) -> tuple[RunnerState, dict[str, jax.Array]]:
        """One warm-up iteration of every member; metrics {name: [M]}."""
        return jax.vmap(self.trainer.sft_iteration)(runner)

    def start_rl(self, runner: RunnerState) -> RunnerState:
        """Every member's hand-over from the warm-up to RL."""
        return jax.vmap(self.trainer.start_rl)(runner)

    def shardings(self, runner_shape: RunnerState):
        """Every leaf's member axis split over the mesh's `data` axis."""
        return jax.tree.map(lambda _: distributed.batch_sharded(self.mesh), runner_shape)

    def label(self, member: int) -> str:
        """A member's name: its swept values and seed (`sigma=0.1,rho=0.2,seed=1`)."""
        seed, values = self.members[member]
        return ",".join(filter(None, (setting_label(values, sep=","), f"seed={seed}")))

    def member_fields(self, member: int) -> dict:
        """What a member's metric rows carry besides its metrics: its index, seed and values."""
        seed, values = self.members[member]
        return {"member": member, "seed": seed, **{f"sweep.{k}": v for k, v in values.items()}}


def member_rows(rows: list[dict], member: int) -> list[dict]:
    """The metric rows of one member, in iteration order."""
    return [r for r in rows if r.get("member") == member]


def summary(rows: list[dict], cfg: TrainConfig, thresholds=(0.8, 0.9)) -> dict:
    """Per member: env steps to each success threshold (None: not reached), final success
    (its last 3 rows the expert did not drive) and the student's own success at the warm-up's
    end (its last warm-up row; None without a warm-up); per setting (members equal but for the
    seed): the mean and 95 % interval over seeds of the final and warm-up success, and of the
    steps to each threshold over the seeds that reached it, with how many did; and each of
    these paired by seed against the first setting ("vs_first", the baseline of a zip sweep)."""
    members = []
    for m, (seed, values) in enumerate(cfg.sweep.members(cfg.seed)):
        mine = [r for r in member_rows(rows, m) if r.get("success") is not None]
        alone = [r for r in mine if acted_alone(r)]  # the expert drove none of them
        tail = [r["success"] for r in alone[-3:]]
        warmup = [r["success"] for r in alone if r.get("warmup")]
        members.append({"member": m, "seed": seed, "values": values,
                        **{_to(t): steps_to(mine, t) for t in thresholds},
                        "final_success": float(np.mean(tail)) if tail else None,
                        "warmup_success": warmup[-1] if warmup else None})
    settings = []
    seeds = cfg.sweep.seeds
    groups = [members[start: start + seeds] for start in range(0, len(members), seeds)]
    for group in groups:
        line = {"values": group[0]["values"], "seeds": [m["seed"] for m in group],
                **{key: _interval([m[key] for m in group if m[key] is not None])
                   for key in ("final_success", "warmup_success")}}
        for t in thresholds:
            reached = [m[_to(t)] for m in group if m[_to(t)] is not None]
            line[_to(t)] = {**_interval(reached), "reached": len(reached)}
        line["vs_first"] = {key: _paired(group, groups[0], key)
                            for key in ("final_success", "warmup_success",
                                        *map(_to, thresholds))}
        settings.append(line)
    return {"grid": cfg.sweep.grid, "members": members, "settings": settings}


def _paired(group: list[dict], first: list[dict], key: str) -> dict:
    """The mean and 95 % interval of `key`'s seed-by-seed difference, group − first (the
    first setting), over the seeds where both have it, with how many do."""
    diffs = [m[key] - f[key] for m, f in zip(group, first, strict=True)
             if m[key] is not None and f[key] is not None]
    return {**_interval(diffs), "pairs": len(diffs)}


def _to(threshold: float) -> str:
    """The summary's key of a success threshold: 0.8 -> "steps_to_80"."""
    return f"steps_to_{round(100 * threshold)}"


def _interval(values: list[float]) -> dict:
    """{"mean", "ci95"} of values (None for none)."""
    if not values:
        return {"mean": None, "ci95": None}
    mean, half = mean_ci95(values)
    return {"mean": mean, "ci95": half}


def table(summary_: dict) -> str:
    """The per-setting summary as a Markdown table."""
    keys = list(summary_["settings"][0]["values"]) if summary_["settings"] else []
    warmup = any(s.get("warmup_success", {}).get("mean") is not None
                 for s in summary_["settings"])
    head = [*(k.split(".", 1)[1] for k in keys), "seeds",
            *(("success after the warm-up",) if warmup else ()), "final success",
            "steps to 80 %", "reached 80 %", "steps to 90 %", "reached 90 %",
            "Δ final success vs first", "Δ steps to 80 % vs first (pairs)"]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for s in summary_["settings"]:
        cells = [value_text(s["values"][k]) for k in keys] + [str(len(s["seeds"]))]
        if warmup:
            cells.append(interval_text(s["warmup_success"], 1.0, 3))
        cells.append(interval_text(s["final_success"], 1.0, 3))
        for t in ("steps_to_80", "steps_to_90"):
            cells += [interval_text(s[t], 1e6, 2, " M"), f"{s[t]['reached']}/{len(s['seeds'])}"]
        paired = s["vs_first"]
        steps = paired["steps_to_80"]
        cells += [interval_text(paired["final_success"], 1.0, 3),
                  f"{interval_text(steps, 1e6, 2, ' M')} ({steps['pairs']})"]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def interval_text(x: dict, scale: float, digits: int, unit: str = "") -> str:
    """A mean ± half-width as table text ("—" for none)."""
    if x["mean"] is None:
        return "—"
    text = f"{x['mean'] / scale:.{digits}f}"
    if x["ci95"] is not None:
        text += f" ± {x['ci95'] / scale:.{digits}f}"
    return text + unit
