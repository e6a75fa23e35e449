"""The pixel-game throughput benchmark runs and reports sane rows (tiny sizes)."""

from __future__ import annotations

from jaxrl_gen.benchmarks import pixel


def test_pixel_benchmark_rows():
    rows = list(pixel.run([4], 3, tasks=("maze",), resets=("auto", "optimistic")))
    assert [(r["task"], r["num_envs"]) for r in rows] == [("maze", 4), ("maze/optimistic", 4)]
    for r in rows:
        assert r["steps_per_s"] > 0 and r["compile_s"] > 0
    assert "| maze | 4 |" in pixel.table(rows)
