#!/usr/bin/env bash
# The guidance study (docs/sweeps.md, "Choosing guidance on some tasks, testing it on others"):
# choose the guided setting on CHOOSE_TASKS (GRPO from scratch, the sparse baseline and three
# guided arms, zip sweeps), then test the choice against the sparse baseline on TEST_TASKS,
# paired by seed, beside the terminal-success sparse baseline, and print both tables. The
# sweeps of one phase run side by side (one GPU holds them); each is stopped with SIGTERM (a
# checkpoint, its rows so far) at its phase's deadline, seconds from the start. Logs and runs
# go under OUT. CHOSEN (the choose phase's printed overrides) skips that phase and tests the
# given setting; a task may be an imported folder, `urdf:<folder>`. ALGO=ppo runs the study with
# PPO (the same arms; GRPO's split advantage is GRPO's own); PHASE=choose stops after choosing.
#
#   OUT=runs/study bash experiments/guidance_study.sh
#   CHOSEN="sweep.reward.lambda_shape=[0,5] ..." TEST_TASKS="laptop urdf:assets/cab" bash experiments/guidance_study.sh
#   CHOOSE_ENVS=64 CHOOSE_STEPS=12800 TEST_ENVS=48 TEST_STEPS=9600 bash experiments/guidance_study.sh  # a CPU smoke run
set -u
PY=${PYTHON:-python}
OUT=${OUT:-runs/guidance_study}
CHOOSE_TASKS=${CHOOSE_TASKS:-drawer door}
TEST_TASKS=${TEST_TASKS:-microwave faucet kitchen_pot}
mkdir -p "$OUT"
T0=$(date +%s)
elapsed() { echo $(( $(date +%s) - T0 )); }
ALGO=${ALGO:-grpo}
GUIDE="sage.reward.alpha=1 sage.reward.progress=one_sided sage.reward.shaping=potential"
[ "$ALGO" = grpo ] && GUIDE="$GUIDE algo.advantage=split"
ARMS="sweep.reward.lambda_shape=[0,1,5,5] sweep.reward.sigma=[1,0.1,0.1,0.1] sweep.reward.rho=[1,0.1,0.1,0.1] sweep.sage.lambda_kcs=[0,0.5,0.5,0]"

# One GPU's memory shared by a phase's processes (JAX takes 75 % per process by default).
share() { [ -n "${MEM_FRACTION:-}" ] && echo "$MEM_FRACTION" || $PY -c "print(round(0.9 / $1, 2))"; }

# sweep TASK ENVS STEPS SEEDS NAME DEADLINE OVERRIDES...: one zip sweep in the background
sweep() {
  local task=$1 envs=$2 steps=$3 seeds=$4 name=$5 deadline=$6; shift 6
  timeout -s TERM -k 30 $(( deadline - $(elapsed) )) $PY train.py task="$task" algo="$ALGO" \
    warmup=none num_envs="$envs" total_steps="$steps" rollout_log_every=0 \
    checkpoint_every=1000 stop_at_success=0.8 $GUIDE sweep.grid=zip sweep.seeds="$seeds" \
    run_dir="$OUT/$name" "$@" > "$OUT/$name.log" 2>&1 &
}

# run_name TASK: a run directory's name for a task (an imported folder by its last component)
run_name() { local t=${1#urdf:}; echo "${t##*/}"; }

if [ -n "${CHOSEN:-}" ]; then
  chosen=$CHOSEN
else
  export XLA_PYTHON_CLIENT_MEM_FRACTION=$(share $(echo $CHOOSE_TASKS | wc -w))
  for t in $CHOOSE_TASKS; do
    sweep "$t" "${CHOOSE_ENVS:-4096}" "${CHOOSE_STEPS:-8000000}" "${CHOOSE_SEEDS:-2}" \
      "choose_$(run_name "$t")" "${CHOOSE_END_S:-100000}" $ARMS
  done
  wait
  chosen=$($PY -m experiments.guidance_speedup choose "$OUT"/choose_*/) || exit 1
  echo "chosen: $chosen ($(elapsed) s)"
  echo "$chosen" > "$OUT/chosen.txt"
  $PY -m experiments.guidance_speedup table "$OUT"/choose_*/ | tee "$OUT/choose_table.md"
  [ "${PHASE:-both}" = choose ] && exit 0
fi
# Beside each test sweep, the second baseline: sparse with the terminal (latched) success
# signal, the paper's binary success (TERMINAL=0 leaves it out).
TEST_SWEEPS=$(( $(echo $TEST_TASKS | wc -w) * (1 + ${TERMINAL:-1}) ))
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(share $TEST_SWEEPS)
for t in $TEST_TASKS; do
  sweep "$t" "${TEST_ENVS:-3072}" "${TEST_STEPS:-8000000}" "${TEST_SEEDS:-3}" "test_$(run_name "$t")" \
    "${TEST_END_S:-100000}" $chosen
  if [ "${TERMINAL:-1}" = 1 ]; then
    sweep "$t" $(( ${TEST_ENVS:-3072} / 2 )) "${TEST_STEPS:-8000000}" "${TEST_SEEDS:-3}" \
      "test_$(run_name "$t")_terminal" "${TEST_END_S:-100000}" sage.reward.success=terminal \
      "sweep.reward.lambda_shape=[0]" "sweep.sage.lambda_kcs=[0]"
  fi
done
wait
$PY -m experiments.guidance_speedup table "$OUT"/test_*/ | tee "$OUT/test_table.md"
echo "done at $(elapsed) s"
