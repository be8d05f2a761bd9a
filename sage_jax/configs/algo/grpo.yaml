name: grpo
learning_rate: 3.0e-4
anneal_lr: true
group_size: 8
epochs: 4
minibatches: 4
clip_eps: 0.2
kl_beta: 0.0
entropy_coef: 0.0
max_grad_norm: 0.5
eps: 1.0e-6
min_std: 0.0         # the RL policy's std floor (a warm-up fits it far below RL's steps)
target_kl: null      # stop an iteration's gradient steps once the KL to the rollout policy passes it
obs_norm_in_rl: true # RL's batches update the observation normaliser (false: the warm-up's stays)
advantage: group      # or split / split_group: success part within the group, dense part centred over the batch / the group
balance_parts: false # true: on a task with several target parts, each part's advantages at the batch's RMS
