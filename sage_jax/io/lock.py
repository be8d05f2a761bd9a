"""One writer per run directory: `hold(run_dir)` takes `run_dir/.lock` (an flock, with the
holder's pid in the file) for as long as a run trains there; a directory it made that holds
nothing else at the end is removed again. The kernel drops the lock when its
process ends however it ends, so a lock file left by a killed run is taken over."""

from __future__ import annotations

import contextlib
import fcntl
import os
import pathlib
from collections.abc import Iterator

LOCK_NAME = ".lock"


class RunLockError(RuntimeError):
    """The run directory is in use by another process."""


@contextlib.contextmanager
def hold(run_dir: str | os.PathLike) -> Iterator[pathlib.Path]:
    """Hold `run_dir`'s lock while the block runs; RunLockError naming the holder's pid when
    another process holds it."""
    run_dir = pathlib.Path(run_dir)
    created = not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOCK_NAME
    f = open(path, "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "unknown"
        f.close()
        raise RunLockError(f"run directory {run_dir} is in use by process {holder} (it holds "
                           f"{path}); wait for that run to end, or give another run_dir") from None
    try:
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        yield path
    finally:
        f.close()  # releases the flock; the file stays (deleting it would race a new holder)
        if created and [p.name for p in run_dir.iterdir()] == [LOCK_NAME]:
            path.unlink()  # a run refused before it wrote anything leaves no directory
            run_dir.rmdir()
