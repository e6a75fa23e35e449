"""Throughput benchmarks (wired into ``python -m jaxrl_gen.bench``)."""
