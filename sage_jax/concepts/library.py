"""The registry of concepts (structural + manipulation blueprints) by name, and the object
categories built from them with their training / held-out split.

The split follows the paper's appendix (concept-instantiation reliability table): bucket and
pot are held-out (testing) categories there; the cabinet-like and hinged categories, the
window and the kettle are training ones (the kettle's lid is the training part lifted off by
a knob, as the held-out pot's lid is). Laptop is not in that table; it is a training category
here.
"""

from __future__ import annotations

import dataclasses

from sage_jax.concepts import blueprints as bp

CONCEPTS: dict[str, bp.Blueprint] = {b.name: b for b in (
    bp.PrismaticDrawer(), bp.RevoluteDoor(), bp.Microwave(), bp.Laptop(), bp.Faucet(),
    bp.KitchenPot(), bp.Bucket(), bp.StorageFurniture(), bp.SlidingWindow(), bp.Kettle(),
    bp.Wardrobe())}

TRAIN, TEST = "train", "test"


@dataclasses.dataclass(frozen=True)
class Category:
    """An object category: the concept its instances are drawn from and its split."""

    name: str
    concept: str
    split: str


CATEGORIES: dict[str, Category] = {c.name: c for c in (
    Category("drawer", "prismatic_drawer", TRAIN),
    Category("door", "revolute_door", TRAIN),
    Category("microwave", "microwave", TRAIN),
    Category("laptop", "laptop", TRAIN),
    Category("faucet", "faucet", TRAIN),
    Category("storage_furniture", "storage_furniture", TRAIN),
    Category("window", "sliding_window", TRAIN),
    Category("kettle", "kettle", TRAIN),
    Category("kitchen_pot", "kitchen_pot", TEST),
    Category("bucket", "bucket", TEST),
)}


def get(name: str) -> bp.Blueprint:
    """The blueprint registered as `name`."""
    if name not in CONCEPTS:
        raise KeyError(f"unknown concept '{name}'; allowed: {sorted(CONCEPTS)}")
    return CONCEPTS[name]


def categories(split: str) -> tuple[str, ...]:
    """Names of the categories in `split` ('train' or 'test'), sorted."""
    if split not in (TRAIN, TEST):
        raise ValueError(f"unknown split '{split}'; allowed: '{TRAIN}', '{TEST}'")
    return tuple(sorted(c.name for c in CATEGORIES.values() if c.split == split))
