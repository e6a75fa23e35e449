"""Run by test_sharding.py in a subprocess with 4 forced host devices (XLA_FLAGS): trains tiny
configurations on 1 and on 4 devices and prints their metrics as JSON."""

import json
import sys

import jax

from conftest import tiny
from jaxrl_gen.launch import train_run


def rows(d):
    return [json.loads(l) for l in open(f"{d}/metrics.jsonl")]


def main(out: str) -> None:
    assert jax.device_count() == 4, jax.devices()
    res = {}
    runs = tiny(num_seeds=4)
    res["runs_1"] = rows(train_run(runs.replace(devices=1), f"{out}/runs1", progress=False).run_dir)
    res["runs_4"] = rows(train_run(runs.replace(devices=4, parallel="runs"), f"{out}/runs4", progress=False).run_dir)
    dp = tiny(num_envs=8, num_minibatches=2)
    res["envs_1"] = rows(train_run(dp.replace(devices=1), f"{out}/envs1", progress=False).run_dir)
    res["envs_4"] = rows(train_run(dp.replace(devices=4, parallel="envs"), f"{out}/envs4", progress=False).run_dir)
    # a run directory written with 4 devices, stopped after one chunk (resumed on 1 device by the test)
    train_run(runs.replace(devices=4, total_steps=4 * 8 * 6), f"{out}/moved", progress=False, stop_after_chunks=1)
    cfg_json = json.load(open(f"{out}/runs4/config.json"))
    res["layout_runs"] = cfg_json["layout"]
    res["layout_envs"] = json.load(open(f"{out}/envs4/config.json"))["layout"]
    print("RESULT " + json.dumps(res))


if __name__ == "__main__":
    main(sys.argv[1])
