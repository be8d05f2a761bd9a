"""sage-jax: SAGE (Spatial Analytic-concept Guided Enhancement) on batched MuJoCo-MJX."""

import os

__version__ = "0.1.0"

# XLA's concurrency-optimised CPU scheduler deadlocks stepping the free-object scenes at
# B >= 256 (the step never returns; jax 0.10.2, 2-core CPU): off unless XLA_FLAGS names it.
# XLA reads the flags when its backend starts, so this holds where sage_jax is imported first.
CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
_flags = os.environ.get("XLA_FLAGS", "")
if CPU_SCHEDULER_FLAG not in _flags:
    os.environ["XLA_FLAGS"] = f"{_flags} {CPU_SCHEDULER_FLAG}=false".strip()
