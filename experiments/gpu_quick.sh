#!/usr/bin/env bash
# The shortest GPU pass over the issues' headline numbers (for a short lease): KeyCorridorS3R3 vs
# navix, maze rendered steps/s, sweep scaling on GridNav. Logs under $OUT.
set -uo pipefail
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl >/dev/null 2>&1
mkdir -p /tmp/stubs
for m in wandb rlax tyro; do python3 -c "import $m" 2>/dev/null || { mkdir -p /tmp/stubs/$m; : > /tmp/stubs/$m/__init__.py; : > /tmp/stubs/$m/util.py; }; done
export PYTHONPATH=/tmp/site:$PWD/src:/tmp/stubs PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/gpu.txt
run() { echo "=== $* $(date +%T)"; "$@" 2>&1 | grep -v warp | tee -a "$OUT/quick.log"; }
run python3 -m jaxrl_gen.benchmarks.minigrid --tasks KeyCorridorS3R3 --batch-sizes 4096 16384 --num-steps 100 --resets optimistic auto
run python3 -m jaxrl_gen.benchmarks.pixel --tasks maze --batch-sizes 4096 16384 --num-steps 100 --resets optimistic auto
run python3 -m jaxrl_gen.bench --suites sweep --sweep-runs 1 32 128 512 --sweep-envs GridNav-5x5 --sweep-num-envs 64 --train-updates 5
