"""The config, the rollout engine, the scripted expert and the trainers: online PPO and GRPO
(after the SFT warm-up), offline SFT and CQL on recorded datasets."""
