#!/usr/bin/env bash
# The shortest GPU pass over the issues' headline numbers (for a short lease), each step capped:
# KeyCorridorS3R3 vs navix/xminigrid, maze rendered steps/s, sweep scaling on GridNav, the PPO-on-maze
# split, RIDE thesis setup on MultiRoom-N12-S10 at 256 envs. Logs and JSON under $OUT (rows saved as they come).
set -uo pipefail
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl >/dev/null 2>&1
mkdir -p /tmp/stubs
for m in wandb rlax tyro; do python3 -c "import $m" 2>/dev/null || { mkdir -p /tmp/stubs/$m; : > /tmp/stubs/$m/__init__.py; : > /tmp/stubs/$m/util.py; }; done
export PYTHONPATH=/tmp/site:$PWD/src:/tmp/stubs PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/gpu.txt
run() { local cap=$1; shift; echo "=== $* $(date +%T)"; timeout "$cap" "$@" 2>&1 | grep -v warp | tee -a "$OUT/quick.log"; }
run 90 python3 -m jaxrl_gen.benchmarks.minigrid --tasks KeyCorridorS3R3 --batch-sizes 1 64 1024 4096 16384 --num-steps 100
run 60 python3 -m jaxrl_gen.bench --suites pixel --batch-sizes 64 1024 4096 16384 --num-steps 100 --json $OUT/bench_pixel.json
run 80 python3 -m jaxrl_gen.bench --suites sweep --sweep-runs 1 8 32 128 512 --sweep-envs GridNav-5x5 --sweep-num-envs 64 --train-updates 5 --json $OUT/bench_sweep.json
run 60 python3 -m jaxrl_gen.bench --suites split --split-env maze --split-num-envs 1024 --split-torso impala --train-updates 1 --json $OUT/bench_split.json
run 110 python3 -m jaxrl_gen.bench --suites explore --explore-configs experiments/ride/MultiRoom-N12-S10.toml --explore-num-envs 256 --train-updates 3 --json $OUT/bench_explore.json
