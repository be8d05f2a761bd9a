"""Rollouts, the scripted expert and the trainers (PPO, GRPO, SFT, CQL)."""
