"""Offline data: recording a policy's episodes into datasets (`python -m sage_jax.data.record`);
the on-disk format is `sage_jax.io.dataset`."""
