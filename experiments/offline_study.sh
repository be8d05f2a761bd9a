#!/usr/bin/env bash
# The offline study (docs/datasets.md, "Learning from a dataset"): per task, record a
# mixed-quality dataset (EPISODES episodes: 10 % scripted expert, 40 % expert with N(0, 0.3²)
# action noise, 50 % uniform random) and a small-demo one (DEMOS clean expert episodes), then
# train on each, as sweeps of SEEDS seeds paired by seed: algo=sft without and with L_kcs
# (BC, SAGE-SFT) and algo=cql on success alone and on r_t with R_AC (α = 1, the paper's 0.8:
# CQL-sparse, SAGE-CQL). REC_JOBS recordings, then JOBS sweeps, run side by side (each
# process with 0.8 / jobs of the GPU's memory unless XLA_PYTHON_CLIENT_MEM_FRACTION is set);
# the table is printed at the end. EXTRA adds train.py overrides to every training run (with
# ALGOS=cql, EXTRA=algo.calibrated=true: Cal-QL's floor; an algo that lacks a key refuses it).
#
#   OUT=runs/offline bash experiments/offline_study.sh
#   TASKS=drawer ALGOS=sft EPISODES=100 UPDATES=200 PER_IT=100 ENVS=12 bash experiments/offline_study.sh  # a CPU smoke run
set -u
PY=${PYTHON:-python}
OUT=${OUT:-runs/offline_study}
TASKS=${TASKS:-drawer door microwave}
ALGOS=${ALGOS:-sft cql}
EPISODES=${EPISODES:-500}
DEMOS=${DEMOS:-25}
SEEDS=${SEEDS:-3}
JOBS=${JOBS:-1}
REC_JOBS=${REC_JOBS:-1}
mkdir -p "$OUT/data"

# share JOBS: the memory fraction of one of JOBS processes side by side on a GPU
share() { echo "${XLA_PYTHON_CLIENT_MEM_FRACTION:-$(awk -v n="$1" 'BEGIN { print 0.8 / n }')}"; }
# wait_below N: block while N or more background jobs run
wait_below() { while [ "$(jobs -rp | wc -l)" -ge "$1" ]; do sleep 2; done; }

# record TASK NAME POLICY NOISE EPISODES SEED: one dataset folder (kept if already recorded)
record() {
  local dir="$OUT/data/$1/$2"
  [ -f "$dir/meta.json" ] && return
  XLA_PYTHON_CLIENT_MEM_FRACTION=$(share "$REC_JOBS") $PY -m sage_jax.data.record task="$1" \
    policy="$3" noise="$4" episodes="$5" num_envs=50 seed="$6" out="$dir" 2>&1 | grep -v -i warn &
  wait_below "$REC_JOBS"
}

for t in $TASKS; do
  record "$t" expert expert 0 $((EPISODES / 10)) 0
  record "$t" noisy expert 0.3 $((EPISODES * 4 / 10)) 1
  record "$t" random random 0 $((EPISODES / 2)) 2
  record "$t" demos expert 0 "$DEMOS" 3
done
wait

declare -A ARMS=([sft]="sweep.sage.lambda_kcs=[0,0.5]" [cql]="sweep.reward.alpha=[1,0.8]")
for algo in $ALGOS; do
  for t in $TASKS; do
    d="$OUT/data/$t"
    for regime in mixed demos; do
      data="[$d/demos]"
      [ "$regime" = mixed ] && data="[$d/expert,$d/noisy,$d/random]"
      name="${algo}_${t}_${regime}"
      XLA_PYTHON_CLIENT_MEM_FRACTION=$(share "$JOBS") \
        $PY train.py task="$t" algo="$algo" data="$data" num_envs="${ENVS:-192}" \
        algo.updates="${UPDATES:-20000}" algo.updates_per_iteration="${PER_IT:-1000}" \
        sweep.seeds="$SEEDS" ${ARMS[$algo]} run_dir="$OUT/$name" rollout_log_every=0 \
        checkpoint_every=5 ${EXTRA:-} > "$OUT/$name.log" 2>&1 &
      wait_below "$JOBS"
    done
  done
done
wait
$PY -m experiments.offline_table "$OUT"/*_*_*/ | tee "$OUT/table.md"
