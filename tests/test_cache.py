"""The entry points' compilation cache: a directory the caller chose is kept."""

import jax

from sage_jax.cache import DEFAULT_DIR, use_compilation_cache


def test_an_entry_point_keeps_the_cache_its_caller_chose(tmp_path):
    before = jax.config.jax_compilation_cache_dir
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path))
        assert use_compilation_cache() == str(tmp_path)  # eval.py, benchmarks: no path
        assert jax.config.jax_compilation_cache_dir == str(tmp_path)
        assert use_compilation_cache("runs/cache") == "runs/cache"  # train.py: cfg.cache_dir
        assert jax.config.jax_compilation_cache_dir == "runs/cache"
        jax.config.update("jax_compilation_cache_dir", None)
        assert use_compilation_cache() == DEFAULT_DIR
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
