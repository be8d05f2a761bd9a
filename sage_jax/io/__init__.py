"""Checkpoints, metrics logs, MCAP rollout logs, plots and videos."""
