# SAGE-CQL on a recorded dataset (data=...): CQL(H) with a SAC actor, r_t of sage.reward
# recomputed from the recorded concept parameters (sage.reward.mode=sparse: success alone)
name: cql
updates: 20000             # gradient steps in all
updates_per_iteration: 1000 # then one closed-loop episode of num_envs envs (the policy's mode)
batch_size: 256
learning_rate: 3.0e-4
max_grad_norm: 10.0
gamma: 0.99
tau: 0.005                 # Polyak rate of the target Q networks
hidden: [256, 256]         # each Q network's MLP
cql_weight: 5.0            # α_cql, the conservative penalty's weight
cql_samples: 10            # uniform and policy actions per state in its log-sum-exp
lagrange: false            # tune a multiplier holding the penalty's gap at target_gap
target_gap: 1.0
calibrated: false          # Cal-QL: the policy actions' Q floored at the data's return-to-go
target_entropy: null       # the actor's entropy target (null: −action size)
