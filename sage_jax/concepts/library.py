"""The registry of concepts (structural + manipulation blueprints) by name."""

from __future__ import annotations

from sage_jax.concepts.blueprints import Blueprint, PrismaticDrawer, RevoluteDoor

CONCEPTS: dict[str, Blueprint] = {
    "prismatic_drawer": PrismaticDrawer(),
    "revolute_door": RevoluteDoor(),
}


def get(name: str) -> Blueprint:
    """The blueprint registered as `name`."""
    if name not in CONCEPTS:
        raise KeyError(f"unknown concept '{name}'; allowed: {sorted(CONCEPTS)}")
    return CONCEPTS[name]
