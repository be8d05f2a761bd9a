"""The throughput benchmarks' timer: it hands back the work it timed, finished; and items
are all prepared, side by side, before any is timed."""

import threading

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.env_throughput import prepare_then_time, seconds_per_call


def test_the_timer_returns_the_last_calls_finished_output():
    calls = []

    @jax.jit
    def double(x):
        return 2 * x

    def counted(x):
        calls.append(x)
        return double(x)

    seconds, out = seconds_per_call(counted, jnp.arange(4.0), repeats=3)
    assert seconds > 0
    assert len(calls) == 4  # one compile call, then the timed ones; none after them
    assert out.is_ready()
    np.testing.assert_array_equal(out, [0.0, 2.0, 4.0, 6.0])


def test_every_item_is_prepared_side_by_side_before_any_is_timed():
    both_preparing = threading.Barrier(2, timeout=20)  # breaks unless two prepare at once
    events = []

    def prepare_one(item):
        both_preparing.wait()
        events.append(("prepared", item))
        return item * 10

    def time_one(prepared):
        events.append(("timed", prepared))
        return prepared + 1

    assert prepare_then_time([1, 2], prepare_one, time_one, threads=2) == [11, 21]
    assert sorted(events[:2]) == [("prepared", 1), ("prepared", 2)]
    assert events[2:] == [("timed", 10), ("timed", 20)]
