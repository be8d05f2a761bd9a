#!/usr/bin/env bash
# The paper's ablation in the regimes where the concept expert's estimates could matter
# (docs/concept_expert.md): the four arms (SAGE, without L_align, the simulator's P_k^t, the
# simulator's P_k^t and P_s) as one population per (regime, task, algorithm), SEEDS seeds each,
# paired by seed, then each population's table (experiments.ablation_table).
#   revolute: door and microwave, where an axis-origin error bends v* along the arc;
#   held_out: bucket and kitchen_pot, guided by their concept class (sage.path=class, fitted);
#   kernels:  drawer from one warm-up iteration at the task-scale kernels σ = ρ = 0.1.
# JOBS populations share the accelerator at a time (their compiles overlap), each stopped with
# SIGTERM (a checkpoint, its rows so far) DEADLINE seconds after it starts; TASKS replaces each
# regime's tasks; EXTRA holds more overrides for every population. Runs and logs go under OUT.
#
#   OUT=runs/ablation bash experiments/ablation_study.sh
#   REGIMES=revolute ALGOS=grpo JOBS=2 DEADLINE=540 bash experiments/ablation_study.sh  # one GPU call
#   REGIMES=kernels ALGOS=grpo SEEDS=2 ENVS=64 STEPS=6400 bash experiments/ablation_study.sh  # a CPU smoke run
set -u
PY=${PYTHON:-python}
OUT=${OUT:-runs/ablation_study}
REGIMES=${REGIMES:-revolute held_out kernels}
ALGOS=${ALGOS:-grpo ppo}
SEEDS=${SEEDS:-5}
ENVS=${ENVS:-2560}       # all members together: 4 arms × SEEDS share them
STEPS=${STEPS:-409600}   # env steps per member
DEADLINE=${DEADLINE:-280}
JOBS=${JOBS:-1}
mkdir -p "$OUT"
ARMS="sage.align=true sweep.grid=zip sweep.seeds=$SEEDS \
  sweep.sage.params=[estimated,estimated,gt_k,gt_all] sweep.sage.lambda_align=[0.5,0,0.5,0.5]"

tasks_of() {
  case $1 in
    revolute) echo "door microwave" ;;
    held_out) echo "bucket kitchen_pot" ;;
    kernels) echo "drawer" ;;
  esac
}

settings_of() {
  case $1 in
    revolute) echo "" ;;
    held_out) echo "sage.path=class sage.fit_steps=100" ;;
    kernels) echo "sft.iterations=1 sage.reward.sigma=0.1 sage.reward.rho=0.1" ;;
  esac
}

run_population() {  # regime task algo: train the population, then its table
  local name="$1-$2-$3" extra
  extra=$([ "$3" = ppo ] && echo "algo.rollout_steps=100")
  # shellcheck disable=SC2046,SC2086
  timeout -s TERM -k 30 "$DEADLINE" $PY train.py task="$2" algo="$3" \
    recipe=vla_ablation num_envs="$ENVS" total_steps="$STEPS" checkpoint_every=5 \
    $(settings_of "$1") $extra $ARMS ${EXTRA:-} run_dir="$OUT/$name" > "$OUT/$name.log" 2>&1
  echo "$name: rc $?"
  $PY -m experiments.ablation_table "$OUT/$name" --json "$OUT/$name.table.json" \
    > "$OUT/$name.table.md" && cat "$OUT/$name.table.md"
}

for regime in $REGIMES; do
  for task in ${TASKS:-$(tasks_of "$regime")}; do
    for algo in $ALGOS; do
      while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n; done
      run_population "$regime" "$task" "$algo" &
    done
  done
done
wait
