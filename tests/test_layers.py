"""The package's layering, read from the imports of every module: each layer imports only
layers below it (docs/architecture.md draws them), and the env's internals stay the
trainer's."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).parents[1] / "sage_jax"

# Layer of each top-level unit of sage_jax (a subpackage or a module), lowest first.
LAYERS = {
    "types": 0, "observation": 0, "cache": 0,
    "nn": 1, "io": 1, "concepts": 1,
    "sim": 2, "guidance": 2,
    "tasks": 3,
    "policy": 4, "expert": 4,
    "algos": 5,
    "demo": 6, "data": 6, "interop": 6,
}
# Modules only the trainer's layer may import (the env's state and internals); the dataset
# recorder reads the env's state as the trainer's rollout recorder does.
TRAINER_ONLY = {"sage_jax.sim.env": ("sim", "tasks", "algos", "data")}


def _unit(module: str) -> str:
    """'sage_jax.sim.env' -> 'sim'."""
    return module.split(".")[1]


def _imports(path: pathlib.Path) -> set[str]:
    """The sage_jax modules a file imports (absolute imports; the package uses no others)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("sage_jax.")}
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module == "sage_jax":
                found |= {f"sage_jax.{a.name}" for a in node.names}
            elif node.module.startswith("sage_jax."):
                found.add(node.module)
    return found


def _modules() -> list[tuple[str, pathlib.Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(p for p in parts if p != "__init__")
        if name != "sage_jax":
            out.append((name, path))
    return out


def test_every_unit_has_a_layer():
    units = {_unit(name) for name, _ in _modules()}
    assert units == set(LAYERS), f"units without a layer: {sorted(units - set(LAYERS))}"


@pytest.mark.parametrize("name,path", _modules(), ids=lambda v: str(v))
def test_imports_point_down(name, path):
    unit = _unit(name)
    for target in _imports(path):
        other = _unit(target)
        assert other == unit or LAYERS[other] < LAYERS[unit], (
            f"{name} (layer {LAYERS[unit]}) imports {target} (layer {LAYERS[other]})")
        allowed = TRAINER_ONLY.get(target)
        assert allowed is None or unit in allowed, f"{name} imports {target}"


def test_the_check_sees_an_upward_import(tmp_path):
    """A module of the env importing the trainer is what the check is for."""
    bad = tmp_path / "env.py"
    bad.write_text("from sage_jax.algos import trainer\nimport sage_jax.nn.layers\n")
    assert _imports(bad) == {"sage_jax.algos", "sage_jax.nn.layers"}
    assert LAYERS[_unit("sage_jax.algos")] > LAYERS["sim"]

