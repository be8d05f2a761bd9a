"""Pure-JAX neural-network modules: `*_init(key, ...) -> params` and `apply(params, x)` pairs
over plain dicts of arrays (no framework)."""
