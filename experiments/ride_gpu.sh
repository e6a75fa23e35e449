#!/usr/bin/env bash
# The RIDE chapter's GPU pass (one lease): short learning runs of several methods on one task (the
# seeds of a method side by side in one program), each capped by SECONDS (SIGTERM: the run finishes its
# chunk, writes metrics and a checkpoint, exits); with BENCH=1 first the explore bench (where the time
# of the thesis's RIDE setup goes). Run directories come back as $OUT/ride_runs.tgz.
# Usage on the device: bash experiments/ride_gpu.sh [SECONDS] [CONFIG] [METHOD...]
#   defaults: 150 s, experiments/ride/ppo-MultiRoom-N7-S4.toml, ride none
set -uo pipefail
cap=${1:-150}; config=${2:-experiments/ride/ppo-MultiRoom-N7-S4.toml}; shift $(( $# < 2 ? $# : 2 ))
methods=${*:-ride none}
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl >/dev/null 2>&1
export PYTHONPATH=/tmp/site:$PWD/src PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
if [ "${BENCH:-0}" = 1 ]; then
  echo "=== explore bench $(date +%T)"
  timeout 200 python3 -m jaxrl_gen.bench --suites explore --explore-configs experiments/ride/MultiRoom-N12-S10.toml \
    --explore-num-envs 32 256 --train-updates 3 --json "$OUT/bench_explore.json" 2>&1 | tee "$OUT/bench_explore.log"
fi
task=$(basename "$config" .toml)
for b in $methods; do
  echo "=== $task +$b, 3 seeds, ${cap}s $(date +%T)" | tee -a "$OUT/ride_runs.log"
  timeout -s TERM -k 60 "$cap" python3 -m jaxrl_gen.run --config "$config" \
    --bonus "$b" --num-seeds 3 --out "runs/gpu-$task-$b" --no-progress 2>&1 | tail -4 | tee -a "$OUT/ride_runs.log"
  tar czf "$OUT/ride_runs.tgz" --exclude=checkpoint runs/
done
