#!/usr/bin/env bash
# The RIDE study on one GPU lease, as one set of long runs spread over several device calls.
# Each CONFIG:METHOD runs as its own process (3 seeds side by side in one program), started with
# setsid so it outlives the call that started it: the next call, made while the machine is still
# warm, finds the runs going on, with no recompile and no resume. Runs, logs and a copy of the code
# they import live in $STUDY (outside the repo, so the next call's working-tree sync leaves them alone).
# Each call watches until SECONDS have passed (or every run has ended), then packs what the runs
# have written so far into $OUT: one runs_<task>.tgz per task (no checkpoints, unless CKPT=1; one over the 16 MiB a
# file may bring back comes as runs_<task>.tgz.00, .01, ...: `cat runs_<task>.tgz.?? | tar xz`), logs.tgz (each run's
# log and progress.log: every 20 s, GPU utilisation and memory and each run's env_steps), gpu.txt;
# it also packs every PACK_EVERY s (default 60) while it waits, so a call cut off early still brings them back.
# A call brings back at most 8 files: a task whose runs had all ended by an earlier call's last pack is not packed
# again (PACK_ALL=1 packs it anyway), and progress.log says when $OUT holds more than MAX_FILES (default 8).
# Usage on the device: bash experiments/ride_study.sh SECONDS [CONFIG:METHOD ...]
#   the specs start in order, at most MAX_RUNNING (default 1) at a time, from a detached launcher
#   that goes on across calls: give them to the first call only (a later call may add new ones);
#   (one at a time: an IMPALA program beside another on one GPU made 0.55x its frames alone, ride.md)
#   a CONFIG:METHOD whose run directory exists is left alone;
#   STOP=1: SIGTERM every run at SECONDS-60 (each finishes its chunk, writes metrics and a checkpoint).
#   RUN_ARGS: extra flags for the runs started by this call; NO_WHEELS=1: use the installed packages;
#   WHEELS: the wheel folder to install (default .whl). Training needs only packages the GPU machine has (jax,
#   flax, optax, chex, numpy, matplotlib, pyyaml), so NO_WHEELS=1 is enough; a folder that is carried anyway
#   (such as the old 7 MB .whl-lean of distrax, no longer imported) is installed and left unused.
# Across leases (a machine is given back after 30 minutes held, and each session has its own):
#   CKPT=1 packs each run's latest checkpoint into its runs_<task>.tgz as well (where that comes to over the 16 MiB a
#   file may bring back, the checkpoints go one run per runs_<run>.ckpt.tgz instead). Put those tarballs in
#   CARRY (default .study, an ignored folder; join a split one first: cat runs_<task>.tgz.?? > runs_<task>.tgz)
#   and carry it (with a lean WHEELS folder, to stay under the 64 MiB a call may take): a call that finds a
#   fresh machine unpacks them and resumes each unfinished run from its checkpoint before it starts any new
#   spec (RESUME_ARGS: flags for those, e.g. --total-steps).
set -uo pipefail
cap=$1; shift
t0=$(date +%s)
S=${STUDY:-/tmp/ride_study}
mkdir -p "$S/runs/logs"
if [ ! -d "$S/src" ]; then
  [ "${NO_WHEELS:-0}" = 1 ] || python3 -m pip install -q --no-index --no-deps --no-compile --target "$S/site" "${WHEELS:-.whl}"/*.whl >/dev/null 2>&1
  cp -r src envs "$S/"
  for t in "${CARRY:-.study}"/runs_*.tgz; do  # runs carried from an earlier lease, with their checkpoints
    [ -f "$t" ] && tar xzf "$t" -C "$S/runs" && echo "$(date +%T) carried $(basename "$t")" >> "$S/progress.log"
  done
  (nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no GPU") > "$S/gpu.txt"
  setsid nohup bash -c "while sleep 20; do
      echo \"\$(date +%T) gpu \$(nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader 2>/dev/null)\"
      for m in $S/runs/*/metrics.jsonl $S/runs/*/part-*/metrics.jsonl; do [ -f \$m ] && r=\${m%/metrics.jsonl} && echo \"  \${r#$S/runs/} \$(tail -c 4000 \$m | grep -o '\"env_steps\": [0-9]*' | tail -1)\"; done
    done" >> "$S/progress.log" 2>&1 < /dev/null &
fi
export PYTHONPATH=$S/site:$S/src PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
esc() { printf '%s' "$1" | sed 's/[][\\.*^$+?(){}|]/\\&/g'; }  # a path as a pgrep regex (ride+icm has a +)
S_RE=$(esc "$S")
runs() { pgrep -fc "jaxrl_gen.run .*$S_RE/runs/"; }
training() { pgrep -f "jaxrl_gen.run .*$(esc "$1")( |$)" > /dev/null; }  # a process trains into run directory $1
unfinished() {  # a run directory with a checkpoint short of its budget, and no process training into it
  [ -f "$1/checkpoint/meta.json" ] && ! training "$1" && python3 -c "
import sys; from jaxrl_gen.rundir import RunDir; sys.exit(RunDir(sys.argv[1]).finished())" "$1"
}
start() {  # start() WHAT DIR ARG...: when a slot is free, train into DIR with jaxrl_gen.run ARG..., detached
  local what=$1 name; name=$(basename "$2"); shift 2
  while [ "$(runs)" -ge "${MAX_RUNNING:-1}" ]; do sleep 5; done
  echo "$(date +%T) $what $name" >> "$S/progress.log"
  setsid nohup python3 -m jaxrl_gen.run "$@" --no-progress >> "$S/runs/logs/$name.log" 2>&1 < /dev/null &
  sleep 2
}
if [ "$cap" = __launch ]; then  # detached launcher: the specs in order, at most MAX_RUNNING at a time
  for dir in "$S"/runs/*/; do  # carried runs first, each from its checkpoint
    dir=${dir%/}; unfinished "$dir" || continue
    # shellcheck disable=SC2086
    start resume "$dir" --resume "$dir" ${RESUME_ARGS:-}
  done
  for spec in "$@"; do
    cfg=${spec%%:*}; method=${spec#*:}; task=$(basename "$cfg" .toml); task=${task#ppo-}
    dir=$S/runs/$task-$method
    [ -e "$dir" ] && continue
    # shellcheck disable=SC2086
    start start "$dir" --config "$cfg" --bonus "$method" --num-seeds 3 --log-every 20 --checkpoint-every 25 \
      --out "$dir" ${RUN_ARGS:-}
  done
  exit 0
fi
# a launcher for new specs, or for carried runs when none is going (two resuming one run: the run lock refuses the second)
if [ $# -gt 0 ] || { ls "${CARRY:-.study}"/runs_*.tgz > /dev/null 2>&1 && ! pgrep -f "ride_study.sh __launch" > /dev/null; }; then
  setsid nohup bash "$0" __launch "$@" > /dev/null 2>&1 < /dev/null &
fi
running() { [ "$(runs)" -gt 0 ] || pgrep -f "ride_study.sh __launch" > /dev/null; }
limit=${PACK_LIMIT:-16777216}  # the most bytes one file under $OUT may have and still come back (16 MiB)
tgz() {  # tgz NAME TAR-ARGS...: $OUT/NAME, written aside, then renamed; tar's status 1 (a metrics file grew
  # while it was read) still leaves a whole archive, with that file as far as it had been read; on a worse status
  # the aside file goes and an earlier pack's $OUT/NAME stays
  local name=$1 rc; shift
  tar czf "$OUT/.$name" "$@" 2> /dev/null; rc=$?
  if [ "$rc" -le 1 ]; then mv "$OUT/.$name" "$OUT/$name"; else rm -f "$OUT/.$name"; fi
}
parts() {  # parts NAME: $OUT/NAME, if over $limit, as NAME.00, NAME.01, ... of at most $limit bytes each (written
  # aside, then renamed; `cat NAME.?? > NAME` joins them); the parts of an earlier pack go first
  local f=$OUT/$1 p
  rm -f "$f".[0-9][0-9]
  [ -f "$f" ] && [ "$(stat -c %s "$f")" -gt "$limit" ] || return 0
  split -b "$limit" -d -a 2 "$f" "$OUT/.$1." || { rm -f "$OUT/.$1".[0-9][0-9]; return 0; }  # whole file kept
  rm -f "$f"
  for p in "$OUT/.$1".[0-9][0-9]; do mv "$p" "$OUT/${p##*/.}"; done
}
pack() {  # pack [final]: what the runs have written so far, into $OUT; a task's .delivered_ marker holds the set
  # of runs a final pack brought back with none of them going, and the task is left out while that set is unchanged
  cp "$S/gpu.txt" "$OUT/"
  for d in "$S"/runs/*/; do
    n=$(basename "$d"); [ "$n" = logs ] && continue; echo "${n%-*}"
  done | sort -u | while read -r task; do
    dirs=$(cd "$S/runs" && for d in "$task"-*/; do d=${d%/}; [ "${d%-*}" = "$task" ] && echo "$d"; done)
    done_mark=$S/.delivered_$task
    [ "${PACK_ALL:-0}" != 1 ] && [ -f "$done_mark" ] && [ "$(cat "$done_mark")" = "$dirs" ] && continue
    going=0
    for d in $dirs; do training "$S/runs/$d" && going=1; done
    # with CKPT=1, a task whose tarball with checkpoints came to over what a file may bring back is split from then
    # on (the marker stays in $S, so later packs compress its checkpoints once): the metrics alone, and each run's
    # checkpoint in a tarball of its own (named runs_*.tgz too, so a later lease unpacks it over the run's directory)
    split=$S/.split_$task
    if [ "${CKPT:-0}" = 1 ] && [ ! -e "$split" ]; then
      # shellcheck disable=SC2086
      tgz "runs_$task.tgz" -C "$S/runs" --exclude=lock $dirs
      [ "$(stat -c %s "$OUT/runs_$task.tgz")" -gt "$limit" ] && touch "$split"
    fi
    if [ "${CKPT:-0}" != 1 ] || [ -e "$split" ]; then
      # shellcheck disable=SC2086
      tgz "runs_$task.tgz" -C "$S/runs" --exclude=lock --exclude=checkpoint $dirs
    fi
    parts "runs_$task.tgz"  # metrics of many runs (one row per update each) can come to over what a file may bring back
    if [ "${CKPT:-0}" = 1 ] && [ -e "$split" ]; then
      for d in $dirs; do
        [ -d "$S/runs/$d/checkpoint" ] && tgz "runs_$d.ckpt.tgz" -C "$S/runs" "$d/checkpoint"
      done
    fi
    [ "${1:-}" = final ] && [ "$going" = 0 ] && echo "$dirs" > "$done_mark"
    for f in "$OUT/runs_$task.tgz" $(for d in $dirs; do echo "$OUT/runs_$d.ckpt.tgz"; done); do
      [ -f "$f" ] && [ "$(stat -c %s "$f")" -gt "$limit" ] && echo "$(date +%T) $(basename "$f") is over $limit bytes: it will not come back" >> "$S/progress.log"
    done
  done
  tgz logs.tgz -C "$S" progress.log runs/logs
  n=$(find "$OUT" -maxdepth 1 -type f ! -name '.*' | wc -l)
  [ "$n" -gt "${MAX_FILES:-8}" ] && echo "$(date +%T) $n files in \$OUT, over the ${MAX_FILES:-8} a call brings back" >> "$S/progress.log"
  return 0
}
[ "$cap" = __pack ] && { pack "${1:-}"; exit 0; }  # pack only: __pack [final] (tests/test_ride_study.py)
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
  pkill -TERM -f "jaxrl_gen.run .*$S/runs/"
  while running && [ "$(date +%s)" -lt $(( t0 + cap )) ]; do sleep 2; done
fi
pack final
tail -n 12 "$S/progress.log"
