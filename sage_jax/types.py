"""The PyTreeNode dataclass base (array fields are pytree leaves, the rest is static), and the
episode context the env hands its reward function."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Self

import jax

_STATIC_TYPES = (str, int, float, bool, type(None))


def static_field(**kwargs: Any) -> Any:
    """A dataclass field kept out of the pytree leaves (hashed into the treedef)."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


def _is_static(field: dataclasses.Field, hint: Any) -> bool:
    """A field is static when marked so, or annotated with a plain Python scalar/str/tuple type."""
    if "static" in field.metadata:
        return bool(field.metadata["static"])
    origin = typing.get_origin(hint)
    if origin is tuple:
        return all(a in _STATIC_TYPES or a is Ellipsis for a in typing.get_args(hint))
    return hint in _STATIC_TYPES


class PyTreeNode:
    """Base class: subclasses become frozen dataclasses registered as JAX pytrees.

    Fields annotated `jax.Array`, another PyTreeNode, a dict or anything not a plain Python
    scalar are leaves (traced under jit/vmap); `str`/`int`/`float`/`bool` fields, tuples of them,
    and fields made with `static_field()` are static metadata.
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        dataclasses.dataclass(frozen=True)(cls)
        hints = typing.get_type_hints(cls)
        data, meta = [], []
        for f in dataclasses.fields(cls):
            (meta if _is_static(f, hints.get(f.name, Any)) else data).append(f.name)
        jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)

    def replace(self, **changes: Any) -> Self:
        """A copy with the given fields replaced."""
        return dataclasses.replace(self, **changes)


class EpisodeContext(PyTreeNode):
    """What a reward function reads of its episode besides the state (sim/env.py builds it):
    Φ of the state before this step [] (potential shaping; 0 where unused), whether the episode
    had succeeded before this step [] and whether this step ends it []."""

    potential: jax.Array
    succeeded: jax.Array
    final: jax.Array
