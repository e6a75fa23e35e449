#!/usr/bin/env bash
# The RIDE chapter's GPU pass (one lease): short learning runs of several methods on one or more tasks
# (the seeds of a method side by side in one program), each capped by SECONDS (SIGTERM: the run finishes
# its chunk, writes metrics and a checkpoint, exits); with BENCH=1 first the explore bench (where the time
# of the thesis's RIDE setup goes); with PARALLEL=1 the methods run at the same time as separate
# processes sharing the GPU (each one's memory grows on demand), which fills a GPU that one small
# program leaves idle between kernels. Run directories and each run's log (runs/logs/) come back as
# $OUT/ride_runs.tgz, beside gpu.txt, gpu_util.log and ride_runs.log: the device tool returns at most 8
# files from $OUT, so nothing per run is written there.
# Usage on the device: bash experiments/ride_gpu.sh [SECONDS] [CONFIG[,CONFIG...]] [METHOD...]
#   defaults: 150 s, experiments/ride/ppo-MultiRoom-N7-S4.toml, ride none; every method runs on every
#   config (with PARALLEL=1 all config x method runs at once); extra run flags in RUN_ARGS;
#   RESUME=1 continues runs/gpu-<task>-<method> from its checkpoint (only on a machine still warm from the
#   call that made it: checkpoints stay there, the returned tgz leaves them out)
set -uo pipefail
cap=${1:-150}; IFS=, read -ra configs <<< "${2:-experiments/ride/ppo-MultiRoom-N7-S4.toml}"; shift $(( $# < 2 ? $# : 2 ))
methods=${*:-ride none}
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl >/dev/null 2>&1
export PYTHONPATH=/tmp/site:$PWD/src PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
if [ "${BENCH:-0}" = 1 ]; then
  echo "=== explore bench $(date +%T)"
  timeout 200 python3 -m jaxrl_gen.bench --suites explore --explore-configs experiments/ride/MultiRoom-N12-S10.toml \
    --explore-num-envs 32 256 --train-updates 3 --json "$OUT/bench_explore.json" 2>&1 | tee "$OUT/bench_explore.log"
fi
run_one() {  # CONFIG METHOD
  local task; task=$(basename "$1" .toml)
  if [ "${RESUME:-0}" = 1 ]; then
    set -- "$1" "$2" --resume "runs/gpu-$task-$2"
  else
    set -- "$1" "$2" --config "$1" --bonus "$2" --num-seeds 3 --out "runs/gpu-$task-$2" ${RUN_ARGS:-}
  fi
  mkdir -p runs/logs
  timeout -s TERM -k 60 "$cap" python3 -m jaxrl_gen.run "${@:3}" --no-progress >> "runs/logs/run_$task-$2.log" 2>&1
  echo "=== $task +$2 done $(date +%T): $(tail -2 "runs/logs/run_$task-$2.log" | tr '\n' ' ')" | tee -a "$OUT/ride_runs.log"
}
if [ "${PARALLEL:-0}" = 1 ]; then
  export XLA_PYTHON_CLIENT_PREALLOCATE=false
  echo "=== ${configs[*]}: methods $methods side by side, 3 seeds each, ${cap}s $(date +%T)" | tee -a "$OUT/ride_runs.log"
  for c in "${configs[@]}"; do for b in $methods; do run_one "$c" "$b" & done; done
  ( while sleep 20; do nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader; done ) > "$OUT/gpu_util.log" 2>&1 &
  mon=$!
  wait $(jobs -p | grep -v "^$mon$")
  kill $mon 2>/dev/null
  tar czf "$OUT/ride_runs.tgz" --exclude=checkpoint runs/
else
  for c in "${configs[@]}"; do for b in $methods; do
    echo "=== $(basename "$c" .toml) +$b, 3 seeds, ${cap}s $(date +%T)" | tee -a "$OUT/ride_runs.log"
    run_one "$c" "$b"
    tar czf "$OUT/ride_runs.tgz" --exclude=checkpoint runs/
  done; done
fi
