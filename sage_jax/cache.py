"""The persistent compilation cache the entry points share (compiles are slow on the CPU)."""

import jax

DEFAULT_DIR = ".jax_cache"


def use_compilation_cache(path: str | None = None) -> str:
    """Cache compiled programs in `path`; without one, in the directory already chosen (the
    JAX_COMPILATION_CACHE_DIR variable or an earlier `jax.config.update`), else in .jax_cache.
    Returns the directory in use."""
    chosen = path or jax.config.jax_compilation_cache_dir or DEFAULT_DIR
    jax.config.update("jax_compilation_cache_dir", chosen)
    return chosen
