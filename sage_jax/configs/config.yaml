# python train.py task=drawer algo=grpo [key=value ...]
defaults:
  - algo: grpo
  - _self_
  - recipe: null   # or a named set of overrides (configs/recipe/): recipe=vla_ablation
  - override hydra/job_logging: stdout   # log to the terminal, no train.log in the cwd

task: drawer
warmup: sft        # or none: DAgger-style SFT on the scripted expert first (section sft)
seed: 0
num_envs: 64
total_steps: 256000  # CPU-sized: 30 warm-up + 10 GRPO iterations of 64 envs (on a GPU raise both)
data: []           # dataset folders for the offline algos (algo=sft|cql; docs/datasets.md)
env:               # sage_jax.sim.env.EnvConfig (20 Hz control, 5 substeps of 10 ms)
  control_dt: 0.05
  sim_dt: 0.01
  episode_steps: null # the task's: 100 control steps; 150 drawer_place, 180 stapler_to_drawer, 300 bowl_to_microwave
  max_delta_pos: 0.03
  max_delta_rot: 0.15
  start_jitter: 0.03
  solver_iterations: null  # the task's: 2 for an articulated part, 4 with free objects
  ls_iterations: 6
  impl: auto         # the engine: cpp (MuJoCo's C engine, threaded) on a CPU, else jax (MJX); docs/environments.md
  contacts: minimal  # or full: the whole hand against every object geom, parts against each other
  gripper: binary    # or position: the action's last entry g sets each finger to (1 − g)/2 of its stroke
  camera: false
  camera_width: 32
  camera_height: 32
  wrist_camera: false # a second image from the hand's camera (wrist_depth / wrist_seg)
  success_mode: half_range   # or absolute (the paper's looser motion > 0.01)
  terminate_on_success: false
  engage_distance: 0.03
  grasp_opening: 0.6
  object_points: 256 # the target part's first-frame points the concept expert reads (camera)
  part_weights: null # a several-part task's share of episodes per part, e.g. [1, 1, 2] (null: even)
sage:
  reward:          # guidance.rewards.RewardConfig: r_t = α·I_success + (1−α)·R_AC
    mode: concept  # or sparse: r_t = I_success (the baseline)
    alpha: 0.8     # α in [0, 1]
    w_prog: 2.0    # R_AC = w_prog·φ_prog + w_afford·φ_afford
    w_afford: 1.0
    sigma: 1.0     # φ_prog's kernel width σ > 0 (ΔP_k as a fraction of the range)
    rho: 1.0       # φ_afford's kernel width ρ > 0 (m)
    w_p: 1.0       # Dist's weights of position (m²) and angle (rad²)
    w_q: 0.1
    progress: paper    # or one_sided: φ_prog stays 1 past the goal
    shaping: none      # or potential: dense part λ_shape·(γ·Φ(s') − Φ(s)), Φ = R_AC
    lambda_shape: 1.0
    success: step      # or terminal: I_success once, at the episode's end (latched)
  kcs: true        # λ_k·L_kcs on the action mean's translation
  lambda_kcs: 0.5
  kcs_until_goal: false # true: L_kcs only on held steps before the episode first reaches its goal
  align: false     # λ_a(t)·L_align (needs policy.kind=vla env.camera=true)
  lambda_align: 0.5
  align_horizon: 1.0 # λ_a reaches 0 after this fraction of the RL iterations
  expert: null     # a pre-trained structural head (python -m sage_jax.expert.pretrain --out DIR)
  params: auto     # estimated | gt_k | gt_all (auto: estimated with an expert, else gt_all)
  path: auto       # concept | class: the task's concept or its class's generic part (auto:
                   # the class where the concept is held out of the expert's pre-training)
  fit_steps: 0     # Adam steps fitting the expert's instance to its first frame (0: no fit)
  fit_share: 0.125 # the most envs fitted in a step where not all start (share of num_envs)
sft:               # sage_jax.algos.sft.SFTConfig
  iterations: 30
  epochs: 8
  minibatches: 16  # × 8 epochs: 128 gradient steps an iteration (4 were too few to imitate a grasp)
  learning_rate: 1.0e-3
  max_grad_norm: 1.0
  expert_noise: 0.1
  expert_fraction: 0.5
  student_action: sample  # or mean: what the student executes while β < 1
  expert_envs: 0.0   # the fraction of envs the expert drives throughout (DAgger's aggregate)
policy:
  kind: state      # or vla: the VLA stand-in (set env.camera=true for its image tokens)
  hidden: [128, 128]
  init_log_std: -0.5
  normalize_obs: true
vla:               # sage_jax.policy.vla.VLAConfig
  dim: 64
  depth: 2
  heads: 4
  patch: 8
  feature_layer: 1
  instruction_length: 8
  condition_on_v_star: false
  detach_value: true # the critic reads the pooled tokens without shaping them (PPO)
  init_log_std: -0.5
tracker:           # sage_jax.expert.tracker.TrackerConfig (the dynamic head; with sage.expert)
  dim: 64
  depth: 2         # the paper's: 5
  heads: 4
  weight: 1.0      # of its supervision by the simulator's P_k^t
sweep:             # a population trained side by side in one program (docs/sweeps.md)
  seeds: 1         # seeds per setting: seed, seed + 1, ...
  grid: product    # or zip: setting i takes every swept list's i-th value
  reward:          # a list per swept key, e.g. sweep.reward.sigma=[1,0.1,0.05]
    alpha: null
    w_prog: null
    w_afford: null
    sigma: null
    rho: null
    w_p: null
    w_q: null
    lambda_shape: null
  sage:
    lambda_kcs: null
    lambda_align: null
    align_horizon: null
    params: null     # e.g. [estimated,gt_k,gt_all]: the ablation's arms in one program
  algo:
    learning_rate: null
    entropy_coef: null
    clip_eps: null
    target_kl: null  # e.g. [inf,0.02] (inf: no limit)

run_dir: null      # default runs/<task>-<algo>-<time>
resume: null       # a run directory to continue from its last checkpoint
warmup_from: null  # a run directory whose warm-up RL starts from (not run again; RL keys may differ)
policy_from: null  # a run directory whose newest policy this run starts from, on this run's task
checkpoint_every: 10
keep_checkpoints: 3
rollout_log_every: 50  # iterations between MCAP rollout logs (runs/<id>/rollouts/; 0: never)
rollout_log_envs: 2    # envs per rollout log
max_iterations: null
stop_at_success: null  # stop once every member's own success has reached this (e.g. 0.8)
devices: auto      # data-parallel over all devices (of every host), or N
cache_dir: .jax_cache
deterministic: false  # XLA's deterministic GPU ops: bit-reproducible runs, slower (RESULTS.md)

hydra:
  run:
    dir: .
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
  job:
    chdir: false
