"""jaxrl_gen: end-to-end JAX trainer for general and adaptive RL agents.

Environments are pure-JAX step functions, so a whole training run (env, rollout, losses,
optimiser, evaluation) compiles into one jitted program, vmapped over seeds and hyperparameters.
"""

__version__ = "0.1.0"
