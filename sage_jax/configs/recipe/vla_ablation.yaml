# @package _global_
# The recipe of the paper's ablation on one accelerator (experiments/RESULTS.md, "The ablation
# over three seeds"): the VLA student on the front camera, the H100 concept expert, a warm-up of
# 4 iterations (β falling over all of them, a quarter of the envs expert-driven), then RL at a
# small learning rate with a std floor. PPO's runs add algo.rollout_steps=100.
policy:
  kind: vla
env:
  camera: true
  wrist_camera: false
num_envs: 1024
total_steps: 1126400
sft:
  iterations: 4
  expert_fraction: 1.0
  epochs: 32
  expert_envs: 0.25
  minibatches: 16
algo:
  minibatches: 16
  learning_rate: 3.0e-5
  min_std: 0.1
sage:
  expert: pretrained/concept_expert_h100_32
rollout_log_every: 0
