"""The offline benchmark's stand-in dataset: every field of a recorded dataset's transitions."""

import dataclasses

import jax

from benchmarks.offline_throughput import random_transitions
from sage_jax.algos import offline


def test_random_transitions_fill_every_field_with_one_row_per_transition():
    sizes = {k: 3 for k in offline.state_policy.STATE_KEYS}
    data = random_transitions(8, sizes, 7, jax.random.PRNGKey(0))
    for field in dataclasses.fields(offline.Transitions):
        leaves = jax.tree.leaves(getattr(data, field.name))
        assert leaves and all(x.shape[0] == 8 for x in leaves), field.name
    first = offline.state_policy.STATE_KEYS[0]
    assert data.action.shape == (8, 7) and data.obs[first].shape == (8, 3)
