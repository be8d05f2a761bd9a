# SAGE-SFT on a recorded dataset (data=...): likelihood of its actions + λ_k·L_kcs (sage.kcs)
name: sft
updates: 20000             # gradient steps in all
updates_per_iteration: 1000 # then one closed-loop episode of num_envs envs (the policy's mode)
batch_size: 256
learning_rate: 1.0e-3
max_grad_norm: 10.0
