"""MiniGrid task families (RIDE's chapter) as pure-JAX environments with MiniGrid's exact rules.

Modules: ``engine`` (cells, the 7 actions, the 7x7 egocentric view with ``process_vis``, the full
encoding), ``render`` (RGB renders, pixel-identical to Farama's), ``gen`` (uniform placement),
``multiroom`` (MultiRoom-N*-S*, MultiRoomNoisyTV), ``roomgrid`` (KeyCorridor, ObstructedMaze),
``analysis`` (BFS path lengths, solvability, level statistics), and ``farama`` / ``parity``
(copying Farama levels into our state and replaying them step by step; needs the dev extra).

Presets (``envs/minigrid/*.toml``) use the MiniGrid ids, e.g. ``MiniGrid-KeyCorridorS3R3-v0``, with
short aliases (``KeyCorridorS3R3``). Known, deliberate differences from Farama ``minigrid``:

- ObstructedMaze v0 can write a blocking ball over the first key's box (about 8% of 2Dlhb levels
  become unsolvable there); our generator keeps that cell free.
- ``truncated`` is False on a step that terminates (the core protocol); Farama sets both when
  the episode succeeds on its last allowed step.
- Random numbers come from JAX, so level ``n`` is not Farama's ``reset(seed=n)``; the generator
  distributions match (see ``experiments/results/minigrid_parity.md``).
"""

from jaxrl_gen.envs.minigrid.engine import MiniGridEnv, MiniGridParams, MiniGridState

__all__ = ["MiniGridEnv", "MiniGridParams", "MiniGridState"]
