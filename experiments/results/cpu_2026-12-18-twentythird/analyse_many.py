"""Analyse several run directories (every run index) on one level; print one JSON line per run."""
import json, os, sys
from jaxrl_gen.analysis import exploration as A

level, episodes = int(sys.argv[1]), int(sys.argv[2])
for d in sys.argv[3:]:
    for run in range(3):
        res = A.analyse(d, run=run, level=level, episodes=episodes, out=f"{d}/analysis-l{level}-r{run}" + os.environ.get("SUFFIX", ""), seed=0)
        s = res["summary"]
        print(json.dumps({"dir": d, "run": run, "level": level, **{k: s.get(k) for k in (
            "mean_rooms_reached", "rooms_in_level", "rooms_reached_episodes", "mean_distinct_states",
            "cells_visited", "mean_length", "success_rate", "mean_int_reward_per_step")}}), flush=True)
