#!/usr/bin/env bash
# The RIDE chapter's GPU pass (one lease): where the time of the thesis's RIDE setup goes, then
# short learning runs (seeds side by side in one program), each capped by SECONDS; run directories
# come back as $OUT/ride_runs.tgz. Usage on the device: bash experiments/ride_gpu.sh [SECONDS]
set -uo pipefail
cap=${1:-150}
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl >/dev/null 2>&1
export PYTHONPATH=/tmp/site:$PWD/src PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
echo "=== explore bench $(date +%T)"
timeout 200 python3 -m jaxrl_gen.bench --suites explore --explore-configs experiments/ride/MultiRoom-N12-S10.toml \
  --explore-num-envs 32 256 --train-updates 3 --json "$OUT/bench_explore.json" 2>&1 | tee "$OUT/bench_explore.log"
for b in ride none; do
  echo "=== ppo+$b MultiRoom-N7-S4, 3 seeds, ${cap}s $(date +%T)"
  timeout -s TERM -k 60 "$cap" python3 -m jaxrl_gen.run --config experiments/ride/ppo-MultiRoom-N7-S4.toml \
    --bonus "$b" --num-seeds 3 --out "runs/ppo-n7s4-$b" --no-progress 2>&1 | tail -4 | tee -a "$OUT/ride_runs.log"
done
tar czf "$OUT/ride_runs.tgz" --exclude=checkpoint runs/
