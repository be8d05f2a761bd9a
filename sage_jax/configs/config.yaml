# Top-level config. Until the trainer lands, train.py runs the rollout demo of these tasks.
tasks: [drawer, drawer_close, door]
num_envs: 32
seed: 0
cache_dir: .jax_cache

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
  job:
    chdir: false
