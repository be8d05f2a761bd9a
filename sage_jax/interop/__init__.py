"""Adapters to other frameworks' interfaces (each an optional extra, never imported by the rest
of the package): `interop.brax`, the tasks as brax environments."""
