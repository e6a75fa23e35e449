"""MiniGrid task families (RIDE's chapter) as pure-JAX environments with MiniGrid's exact rules.

``engine`` holds the cells, actions and observations; one module per task family generates
levels. ``farama`` and ``parity`` compare against Farama ``minigrid`` (a dev dependency).
"""

from jaxrl_gen.envs.minigrid.engine import MiniGridEnv, MiniGridParams, MiniGridState

__all__ = ["MiniGridEnv", "MiniGridParams", "MiniGridState"]
