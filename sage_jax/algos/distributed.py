"""Data-parallel training on JAX's own machinery: a 1-D `Mesh` of every device (of every host)
along the `data` axis; envs and their rollouts are sharded along it (`NamedSharding`),
parameters, optimiser state and keys are replicated, and the compiler inserts the gradient
reductions. Multi-host: one process per host, `jax.distributed.initialize` from the usual
environment, only process 0 writes logs and checkpoints."""

from __future__ import annotations

import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

DATA = "data"

# Variables that name a coordinator (the explicit launch) and those of the launchers JAX
# detects on its own (Slurm, Open MPI).
_EXPLICIT = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")
_DETECTED = ("SLURM_JOB_ID", "OMPI_COMM_WORLD_SIZE")


def initialize_from_environment() -> bool:
    """Join a multi-host job when the environment describes one; True if it did.

    Explicit: JAX_COORDINATOR_ADDRESS=host:port JAX_NUM_PROCESSES=N JAX_PROCESS_ID=i on every
    host; otherwise a Slurm or Open MPI launch is detected by JAX itself."""
    if any(k in os.environ for k in _EXPLICIT):
        missing = [k for k in _EXPLICIT if k not in os.environ]
        if missing:
            raise ValueError(f"multi-host launch: {missing} not set (set all of {_EXPLICIT})")
        jax.distributed.initialize(coordinator_address=os.environ["JAX_COORDINATOR_ADDRESS"],
                                   num_processes=int(os.environ["JAX_NUM_PROCESSES"]),
                                   process_id=int(os.environ["JAX_PROCESS_ID"]))
        return True
    if any(k in os.environ for k in _DETECTED) and int(os.environ.get(
            "SLURM_NTASKS", os.environ.get("OMPI_COMM_WORLD_SIZE", "1"))) > 1:
        jax.distributed.initialize()
        return True
    return False


def device_count(devices: str | int) -> int:
    """How many devices `devices` ("auto": all, of every host; or N) names."""
    available = jax.device_count()
    if devices == "auto":
        return available
    try:
        n = int(devices)
    except (TypeError, ValueError):
        raise ValueError(f"devices must be 'auto' or a positive integer, got {devices!r}") from None
    if not 1 <= n <= available:
        raise ValueError(f"devices={n}, but {available} device(s) are available")
    return n


def make_mesh(devices: str | int = "auto") -> Mesh:
    """A 1-D mesh over the first N devices along the `data` axis."""
    return Mesh(np.asarray(jax.devices()[: device_count(devices)]), (DATA,))


def check_batch(num_envs: int, mesh: Mesh, group_size: int | None) -> None:
    """Raise unless the envs split evenly over the devices and (GRPO) no group straddles two."""
    n = mesh.devices.size
    if num_envs % n:
        raise ValueError(f"num_envs ({num_envs}) must be a multiple of the device count ({n})")
    if group_size and (num_envs // n) % group_size:
        raise ValueError(f"num_envs / devices ({num_envs // n}) must be a multiple of grpo "
                         f"group_size ({group_size}) so that no group straddles two devices")


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())


def batch_sharded(mesh: Mesh) -> NamedSharding:
    """Leading (env) axis split along `data`."""
    return NamedSharding(mesh, PartitionSpec(DATA))


def runner_shardings(runner_shape, mesh: Mesh):
    """Shardings for a RunnerState (or its shape): env state along `data`, the rest replicated."""
    envs = jax.tree.map(lambda _: batch_sharded(mesh), runner_shape.env_state)
    rest = jax.tree.map(lambda _: replicated(mesh), runner_shape.replace(env_state=None))
    return rest.replace(env_state=envs)


def constrain_envs(tree, mesh: Mesh | None):
    """Pin a batched env pytree [B, ...] to the `data` axis inside a jit (no-op without mesh)."""
    if mesh is None:
        return tree
    return jax.lax.with_sharding_constraint(tree, batch_sharded(mesh))


def is_main_process() -> bool:
    """Only process 0 writes logs and checkpoints."""
    return jax.process_index() == 0


def gather_to_host(tree):
    """Every leaf as a full host array (across hosts: an all-gather every process joins)."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)
