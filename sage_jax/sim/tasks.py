"""The task registry: `make(name, **overrides)` builds an env, `names()` lists them."""

from __future__ import annotations

import dataclasses
from typing import Any

from sage_jax.concepts import library
from sage_jax.guidance.rewards import RewardConfig
from sage_jax.sim.env import ArticulationEnv, EnvConfig, Task

TASKS: dict[str, Task] = {
    "drawer": Task("drawer", library.get("prismatic_drawer"), "open the drawer",
                   goal_sign=1.0, init_fraction=(0.0, 0.05)),
    "drawer_close": Task("drawer_close", library.get("prismatic_drawer"), "close the drawer",
                         goal_sign=-1.0, init_fraction=(0.8, 1.0)),
    "door": Task("door", library.get("revolute_door"), "open the door",
                 goal_sign=1.0, init_fraction=(0.0, 0.05)),
}


class TaskError(ValueError):
    """An unknown task or override."""


def names() -> list[str]:
    """Registered task names."""
    return sorted(TASKS)


def make(name: str, params: dict | None = None, reward: dict | RewardConfig | None = None,
         **overrides: Any) -> ArticulationEnv:
    """The env of task `name`.

    `params`: group -> name -> value or (lo, hi), narrowing the object's free-parameter ranges;
    `reward`: RewardConfig fields; other keyword arguments: EnvConfig fields.
    """
    if name not in TASKS:
        raise TaskError(f"unknown task '{name}'; allowed: {names()}")
    task = TASKS[name]
    allowed = {f.name for f in dataclasses.fields(EnvConfig)} - {"reward"}
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        raise TaskError(f"unknown env setting(s) {unknown} for task '{name}'; allowed: "
                        f"{sorted(allowed)}")
    if isinstance(reward, dict):
        reward_fields = {f.name for f in dataclasses.fields(RewardConfig)}
        bad = sorted(set(reward) - reward_fields)
        if bad:
            raise TaskError(f"unknown reward setting(s) {bad}; allowed: {sorted(reward_fields)}")
        reward = RewardConfig(**reward)
    config = EnvConfig(**overrides, reward=reward or RewardConfig())
    ranges = task.blueprint.narrow(params or {})
    return ArticulationEnv(task, config, ranges)
