"""The config, the rollout engine, the scripted expert and the trainers (PPO, GRPO, SFT)."""
