# python train.py task=drawer algo=grpo [key=value ...]
defaults:
  - algo: grpo
  - _self_

task: drawer
seed: 0
num_envs: 64
total_steps: 2000000
env: {}            # EnvConfig overrides, e.g. env.episode_steps=80
sage:
  reward: concept  # or sparse (success only, the baseline)
  kcs: true        # λ_k·L_kcs on the action mean's translation
  lambda_kcs: 0.5
policy:
  hidden: [128, 128]
  init_log_std: -0.5

run_dir: null      # default runs/<task>-<algo>-<time>
resume: null       # a run directory to continue from its last checkpoint
checkpoint_every: 10
keep_checkpoints: 3
max_iterations: null
cache_dir: .jax_cache

hydra:
  run:
    dir: .
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
  job:
    chdir: false
