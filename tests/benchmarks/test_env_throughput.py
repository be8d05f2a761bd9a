"""The throughput benchmarks' timer: it hands back the work it timed, finished."""

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.env_throughput import seconds_per_call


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
