"""Shared tiny configurations: every test trains with a few envs, short rollouts and small nets."""

from __future__ import annotations

import os
import tempfile

# Tests run tiny programs: cheaper LLVM optimisation halves XLA's CPU compile time, and the
# persistent cache lets tests that build the same program share one compile.
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")

import jax

jax.config.update("jax_compilation_cache_dir", os.path.join(tempfile.gettempdir(), "jaxrl_gen_test_cache"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

import pytest

from jaxrl_gen.algos.registry import config_for

TINY = dict(num_envs=4, num_steps=8, total_steps=4 * 8 * 4, num_epochs=2, num_minibatches=2,
            hidden=[16], num_eval_envs=4, eval_steps=8, log_every=2)


def tiny(algo: str = "ppo", **kw):
    return config_for(algo, {**TINY, **kw})


@pytest.fixture
def tiny_cfg():
    return tiny
