"""Analytic Concepts: parametric assets, structural and manipulation blueprints (pure JAX)."""
