import jax
import jax.numpy as jnp
import pytest

from sage_jax.types import PyTreeNode, static_field


class Node(PyTreeNode):
    x: jax.Array
    nested: dict
    name: str = "a"
    count: int = 3
    tag: tuple[str, ...] = ("u",)
    forced: jax.Array = static_field(default=None)


def test_array_fields_are_leaves_and_the_rest_static():
    n = Node(x=jnp.ones(2), nested={"y": jnp.zeros(3)})
    leaves, treedef = jax.tree.flatten(n)
    assert [leaf.shape for leaf in leaves] == [(2,), (3,)]
    rebuilt = jax.tree.unflatten(treedef, leaves)
    assert rebuilt.name == "a" and rebuilt.count == 3 and rebuilt.tag == ("u",)


def test_static_fields_change_the_treedef_and_survive_jit():
    a = Node(x=jnp.ones(2), nested={}, name="a")
    b = Node(x=jnp.ones(2), nested={}, name="b")
    assert jax.tree.structure(a) != jax.tree.structure(b)
    out = jax.jit(lambda n: n.replace(x=n.x * n.count))(a)
    assert out.name == "a"
    assert jnp.allclose(out.x, 3.0)


def test_frozen_and_replace_returns_a_copy():
    n = Node(x=jnp.ones(2), nested={})
    with pytest.raises(AttributeError):
        n.x = jnp.zeros(2)
    m = n.replace(count=5)
    assert m.count == 5 and n.count == 3


def test_vmap_over_nodes():
    n = Node(x=jnp.arange(6.0).reshape(3, 2), nested={"y": jnp.ones((3, 4))})
    out = jax.vmap(lambda t: t.x.sum() + t.nested["y"].sum())(n)
    assert out.shape == (3,)
