"""Several devices through JAX's own sharding (a ``Mesh`` and ``NamedSharding``; no hand-rolled
process scheme). Two layouts of the same compiled chunk program:

* ``runs``: the vmapped runs (seeds x settings) split across devices. Runs never talk to each
  other, so each device computes its share of runs with no communication.
* ``envs``: one (or a few) large run(s) data-parallel: the environment batch, the rollout and the
  observations are split across devices along the env axis and the parameters are replicated. XLA
  (GSPMD) partitions the program and inserts the all-reduces of the losses' means, so gradients
  are averaged across devices and the result equals one device's up to float tolerance.

Multi-host: call ``jax.distributed.initialize()`` in each process first; ``jax.devices()`` is
then the global device list and the same mesh code spans the hosts.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from jaxrl_gen.config import ConfigError

LAYOUTS = ("auto", "runs", "envs")
AXIS = "d"

#: TrainState fields whose axis after the runs axis is the env axis
ENV_FIELDS = ("env_state", "obs", "carry", "reset", "episodic", "ret_acc", "mix_acc")


def choose_layout(layout: str, num_devices: int, num_runs: int, num_envs: int) -> str:
    """Resolve ``auto`` and check that the chosen axis divides evenly across devices."""
    if layout not in LAYOUTS:
        raise ConfigError(f"option 'parallel': {layout!r} is not one of {', '.join(LAYOUTS)}")
    if num_devices == 1:
        return "runs"
    if layout == "auto":
        if num_runs % num_devices == 0:
            return "runs"
        if num_envs % num_devices == 0:
            return "envs"
        raise ConfigError(f"{num_devices} devices divide neither the {num_runs} runs nor the {num_envs} envs; "
                          f"choose --devices or sizes that divide")
    n = num_runs if layout == "runs" else num_envs
    if n % num_devices:
        raise ConfigError(f"parallel={layout}: {n} {layout} do not split evenly across {num_devices} devices")
    return layout


def resolve_devices(requested: int) -> list[jax.Device]:
    devs = jax.devices()
    if requested < 0 or requested > len(devs):
        raise ConfigError(f"--devices {requested}: {len(devs)} device(s) visible ({devs[0].platform}); use 1..{len(devs)} "
                          f"or 0 for all")
    return devs[: requested or len(devs)]


class Placement:
    """Where each leaf of the training state and hyperparameters lives."""

    def __init__(self, devices: list[jax.Device], layout: str, num_envs: int):
        self.mesh = Mesh(np.asarray(devices), (AXIS,))
        self.layout = layout
        self.num_envs = num_envs
        self.replicated = NamedSharding(self.mesh, P())
        self.by_run = NamedSharding(self.mesh, P(AXIS))
        self.by_env = NamedSharding(self.mesh, P(None, AXIS))

    @property
    def num_devices(self) -> int:
        return self.mesh.devices.size

    def _leaf(self, x: Any, env_field: bool) -> NamedSharding:
        if self.num_devices == 1 or np.ndim(x) == 0:
            return self.replicated
        if self.layout == "runs":
            return self.by_run
        if env_field and np.ndim(x) >= 2 and np.shape(x)[1] == self.num_envs:
            return self.by_env
        return self.replicated

    def state_shardings(self, state: Any) -> Any:
        fields = {f: getattr(state, f) for f in state.__dataclass_fields__}
        sh = {f: jax.tree_util.tree_map(lambda x, e=f in ENV_FIELDS: self._leaf(x, e), v) for f, v in fields.items()}
        return type(state)(**sh)

    def hp_shardings(self, hp: Any) -> Any:
        return jax.tree_util.tree_map(lambda x: self._leaf(x, False), hp)

    def put(self, state: Any, hp: Any) -> tuple[Any, Any]:
        return (jax.device_put(state, self.state_shardings(state)), jax.device_put(hp, self.hp_shardings(hp)))
