"""jaxrl_gen: end-to-end JAX trainer for general and adaptive RL agents.

Environments are pure-JAX step functions, so a whole training run (env, rollout, losses,
optimiser, evaluation) compiles into one jitted program, vmapped over seeds and hyperparameters.
"""

import os

#: XLA's CPU concurrency-optimised scheduler can deadlock programs that vmap a ``lax.while_loop``
#: (MultiRoom's level generator) over several runs: all threads wait, nothing runs (seen with jax
#: 0.10.2 on 2 cores). Turned off unless the user sets it; it must be set before JAX's CPU backend
#: starts, so import jaxrl_gen before running any JAX computation. The flag only affects the CPU.
_CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
if _CPU_SCHEDULER_FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" {_CPU_SCHEDULER_FLAG}=false").strip()

__version__ = "0.1.0"
