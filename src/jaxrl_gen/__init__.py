"""jaxrl_gen: end-to-end JAX trainer for general and adaptive RL agents.

Environments are pure-JAX step functions, so a whole training run (env, rollout, losses,
optimiser, evaluation) compiles into one jitted program, vmapped over seeds and hyperparameters.
"""

import os

#: Multi-run programs hung on the CPU (2 cores, jax 0.10.2). The cause found: vmapped orthogonal
#: initialisers become batched LAPACK QR kernels that can deadlock XLA's thread pool, now avoided by
#: initialising runs one after another (``Trainer._init_runs``). XLA's concurrency-optimised CPU
#: scheduler, whose removal was the first fix for hanging multi-seed MultiRoom runs, also stays off
#: unless the user sets it (cost measured here: <= 10% of CPU PPO throughput; no effect on GPU). It
#: must be set before JAX's CPU backend starts, so import jaxrl_gen before any JAX computation.
_CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
if _CPU_SCHEDULER_FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" {_CPU_SCHEDULER_FLAG}=false").strip()

__version__ = "0.1.0"
