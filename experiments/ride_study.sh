#!/usr/bin/env bash
# The RIDE study on one GPU lease, as one set of long runs spread over several device calls.
# Each CONFIG:METHOD runs as its own process (3 seeds side by side in one program), started with
# setsid so it outlives the call that started it: the next call, made while the machine is still
# warm, finds the runs going on, with no recompile and no resume. Runs, logs and a copy of the code
# they import live in $STUDY (outside the repo, so the next call's working-tree sync leaves them alone).
# Each call watches until SECONDS have passed (or every run has ended), then packs what the runs
# have written so far into $OUT: one runs_<task>.tgz per task (no checkpoints), logs.tgz (each run's
# log and progress.log: every 20 s, GPU utilisation and memory and each run's env_steps), gpu.txt;
# it also packs every PACK_EVERY s (default 60) while it waits, so a call cut off early still brings them back.
# Usage on the device: bash experiments/ride_study.sh SECONDS [CONFIG:METHOD ...]
#   the specs start in order, at most MAX_RUNNING (default: all) at a time, from a detached launcher
#   that goes on across calls: give them to the first call only (a later call may add new ones);
#   a CONFIG:METHOD whose run directory exists is left alone;
#   STOP=1: SIGTERM every run at SECONDS-60 (each finishes its chunk, writes metrics and a checkpoint).
#   RUN_ARGS: extra flags for the runs started by this call; NO_WHEELS=1: use the installed packages.
set -uo pipefail
cap=$1; shift
t0=$(date +%s)
S=${STUDY:-/tmp/ride_study}
mkdir -p "$S/runs/logs"
if [ ! -d "$S/src" ]; then
  [ "${NO_WHEELS:-0}" = 1 ] || python3 -m pip install -q --no-index --no-deps --no-compile --target "$S/site" .whl/*.whl >/dev/null 2>&1
  cp -r src envs "$S/"
  (nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no GPU") > "$S/gpu.txt"
  setsid nohup bash -c "while sleep 20; do
      echo \"\$(date +%T) gpu \$(nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader 2>/dev/null)\"
      for d in $S/runs/*/; do [ -f \$d/metrics.jsonl ] && echo \"  \$(basename \$d) \$(tail -c 4000 \$d/metrics.jsonl | grep -o '\"env_steps\": [0-9]*' | tail -1)\"; done
    done" >> "$S/progress.log" 2>&1 < /dev/null &
fi
export PYTHONPATH=$S/site:$S/src PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
runs() { pgrep -fc "jaxrl_gen.run .*--out $S/runs/"; }
if [ "$cap" = __launch ]; then  # detached launcher: the specs in order, at most MAX_RUNNING at a time
  for spec in "$@"; do
    cfg=${spec%%:*}; method=${spec#*:}; task=$(basename "$cfg" .toml); task=${task#ppo-}
    dir=$S/runs/$task-$method
    [ -e "$dir" ] && continue
    while [ "$(runs)" -ge "${MAX_RUNNING:-99}" ]; do sleep 5; done
    echo "$(date +%T) start $task-$method" >> "$S/progress.log"
    # shellcheck disable=SC2086
    setsid nohup python3 -m jaxrl_gen.run --config "$cfg" --bonus "$method" --num-seeds 3 --log-every 20 \
      --checkpoint-every 25 --no-progress --out "$dir" ${RUN_ARGS:-} > "$S/runs/logs/$task-$method.log" 2>&1 < /dev/null &
    sleep 2
  done
  exit 0
fi
[ $# -gt 0 ] && setsid nohup bash "$0" __launch "$@" > /dev/null 2>&1 < /dev/null &
running() { [ "$(runs)" -gt 0 ] || pgrep -f "ride_study.sh __launch" > /dev/null; }
pack() {  # what the runs have written so far, into $OUT; each tgz written aside, then renamed
  cp "$S/gpu.txt" "$OUT/"
  for d in "$S"/runs/*/; do
    n=$(basename "$d"); [ "$n" = logs ] && continue; echo "${n%-*}"
  done | sort -u | while read -r task; do
    tar czf "$OUT/.runs_$task.tgz" -C "$S/runs" --exclude=checkpoint --exclude=lock $(cd "$S/runs" && ls -d "$task"-*) \
      && mv "$OUT/.runs_$task.tgz" "$OUT/runs_$task.tgz"
  done
  tar czf "$OUT/.logs.tgz" -C "$S" progress.log runs/logs && mv "$OUT/.logs.tgz" "$OUT/logs.tgz"
}
stop_at=$(( t0 + cap - ${STOP:-0} * 60 ))
sleep 30
last=$(date +%s)
while running && [ "$(date +%s)" -lt "$stop_at" ]; do
  sleep 5
  # every PACK_EVERY s (default 60), so a call cut off by the device's limit still brings back most
  [ $(( $(date +%s) - last )) -ge "${PACK_EVERY:-60}" ] && { pack; last=$(date +%s); }
done
if [ "${STOP:-0}" = 1 ]; then
  pkill -f "ride_study.sh __launch"
  pkill -TERM -f "jaxrl_gen.run .*--out $S/runs/"
  while running && [ "$(date +%s)" -lt $(( t0 + cap )) ]; do sleep 2; done
fi
pack
tail -n 12 "$S/progress.log"
