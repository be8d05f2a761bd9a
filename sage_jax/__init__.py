"""sage-jax: SAGE (Spatial Analytic-concept Guided Enhancement) on batched MuJoCo-MJX."""

__version__ = "0.1.0"
