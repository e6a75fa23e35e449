#!/usr/bin/env bash
# the exploration-only study on the CPU: each method procedural and singleton side by side
cd /work/main && . /work/venv/bin/activate
B="--num-envs 64 --num-seeds 3 --log-every 4 --num-eval-envs 16 --no-progress"
P=experiments/ride/ppo-MultiRoom-N10-S6-noext.toml
while pgrep -f "n10s6-noext-(single-)?ride" > /dev/null; do sleep 10; done
for m in count rnd icm none; do
  T=2000000; [ $m = none ] && T=65536  # no reward at all: the policy stays where it starts
  python -m jaxrl_gen.run --config $P --bonus $m $B --total-steps $T --out runs/n10s6-noext-$m > runs/n10s6-noext-$m.log 2>&1 &
  python -m jaxrl_gen.run --config $P --bonus $m --num-levels 1 $B --total-steps $T --out runs/n10s6-noext-single-$m > runs/n10s6-noext-single-$m.log 2>&1 &
  wait
  echo "$(date +%T) done $m" >> runs/chain-n10s6.txt
done
