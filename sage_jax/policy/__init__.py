"""Policies: the state-observation actor-critic (obs=state) and, built on it, the VLA stand-in."""
