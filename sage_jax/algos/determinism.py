"""Bit-reproducible GPU runs (`deterministic=true`): XLA's deterministic ops. By default a GPU
run's reductions and scatters may add in another order each time, so the same seed and config
give slightly different numbers (a shared warm-up run again is another warm-up). XLA reads its
flags once, when the process starts its first computation."""

from __future__ import annotations

import os

from jax._src import xla_bridge  # backends_are_initialized: no public equivalent

FLAG = "--xla_gpu_deterministic_ops=true"


def use_deterministic_ops(on: bool) -> None:
    """Have this process's XLA run deterministic GPU ops where `on` (a no-op on the CPU, which
    is deterministic already); where off, XLA_FLAGS is left as it is. ValueError where the
    process has already started XLA without them."""
    flags = os.environ.get("XLA_FLAGS", "")
    if not on or FLAG in flags.split():
        return
    if xla_bridge.backends_are_initialized():
        raise ValueError("deterministic=true: this process started XLA without deterministic "
                         f"ops (XLA_FLAGS is read once); run it in a new process, or start "
                         f"the process with XLA_FLAGS={FLAG}")
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
