"""The throughput benchmarks' timer: it hands back the work it timed, finished."""

import fcntl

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


def test_a_jitted_fn_is_compiled_before_the_lock_and_timed_holding_it(tmp_path):
    lock = tmp_path / "device.lock"
    held = []

    @jax.jit
    def double(x):
        other = open(lock, "a")  # traced once, at compile: the lock must be free then
        try:
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(other, fcntl.LOCK_UN)
            held.append(False)
        except BlockingIOError:
            held.append(True)
        finally:
            other.close()
        return 2 * x

    seconds, out = seconds_per_call(double, jnp.arange(3.0), repeats=2, lock=str(lock))
    assert held == [False]
    np.testing.assert_array_equal(out, [0.0, 2.0, 4.0])
