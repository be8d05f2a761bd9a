name: ppo
learning_rate: 3.0e-4
anneal_lr: true
rollout_steps: 20
epochs: 4
minibatches: 4
gamma: 0.99
gae_lambda: 0.95
clip_eps: 0.2
value_coef: 0.5
entropy_coef: 0.0
max_grad_norm: 0.5
normalize_advantages: true
min_std: 0.0         # the RL policy's std floor (a warm-up fits it far below RL's steps)
target_kl: null      # stop an iteration's gradient steps once the KL to the rollout policy passes it
obs_norm_in_rl: true # RL's batches update the observation normaliser (false: the warm-up's stays)
