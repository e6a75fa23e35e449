"""Actor-critic networks: torsos (MLP, MiniGrid conv, IMPALA ResNet), categorical and
diagonal-Gaussian heads (``distributions``), optional (stacked) recurrent core, shared or separate policy/value nets.

Every network exposes one signature, used by rollouts and losses alike::

    carry, out = net.apply(params, carry, obs, reset)

``obs`` has a leading batch axis (``sequence=True``: time then batch, for a learner's unroll);
``reset`` (bool, same leading axes) says "this observation starts an episode" and zeroes the
recurrent carry first. ``out`` is a :class:`NetOutput`. Parameters are a
dict of *groups* (``{"agent": ...}`` for a shared net, ``{"policy": ..., "value": ...}`` for
separate ones); each group gets its own optimiser in the training core.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from flax.linen.recurrent import DenseParams

from jaxrl_gen.config import RNN_INITS
from jaxrl_gen.distributions import Categorical, DiagGaussian, Distribution
from jaxrl_gen.envs.spaces import Box, Discrete

TORSOS = ("mlp", "minigrid", "impala")
CELLS = ("none", "lstm", "gru")


@struct.dataclass
class NetOutput:
    """Policy-distribution parameters, value and the policy features (for auxiliary losses)."""

    dist_params: Any
    value: jax.Array
    features: jax.Array


def _ortho(scale: float) -> Callable:
    return nn.initializers.orthogonal(scale)


class MLPTorso(nn.Module):
    hidden: Sequence[int] = (64, 64)
    activation: str = "tanh"

    @nn.compact
    def __call__(self, x):
        x = x.reshape((x.shape[0], -1)).astype(jnp.float32)
        act = getattr(nn, self.activation)
        for h in self.hidden:
            x = act(nn.Dense(h, kernel_init=_ortho(np.sqrt(2)))(x))
        return x


class StridedConv3x3(nn.Module):
    """``nn.Conv(features, (3, 3), strides=2, padding=1)`` with the same parameters (``kernel``
    HWIO, ``bias``), computed as 9 strided slices and one matmul: 3-4x faster than XLA's CPU
    convolution on MiniGrid's 7x7 views (measured at batch 64-2048), and the same function."""

    features: int
    kernel_init: Callable = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        n, h, w, c = x.shape
        kernel = self.param("kernel", self.kernel_init, (3, 3, c, self.features))
        bias = self.param("bias", nn.initializers.zeros_init(), (self.features,))
        ho, wo = (h - 1) // 2 + 1, (w - 1) // 2 + 1
        xp = jnp.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
        cols = [xp[:, i:i + 2 * ho - 1:2, j:j + 2 * wo - 1:2, :] for i in range(3) for j in range(3)]
        return jnp.concatenate(cols, -1) @ kernel.reshape(9 * c, self.features) + bias


class MiniGridTorso(nn.Module):
    """RIDE's MiniGrid conv stack: 3 x [conv 3x3 stride 2 padding 1, ELU] (7x7 -> 4 -> 2 -> 1), then
    ReLU dense layers (always ReLU: the ``activation`` option is the MLP torso's)."""

    channels: Sequence[int] = (32, 32, 32)
    hidden: Sequence[int] = (256,)
    scale: float = 1.0

    @nn.compact
    def __call__(self, x):
        x = x.astype(jnp.float32) * self.scale
        for i, c in enumerate(self.channels):
            x = nn.elu(StridedConv3x3(c, _ortho(np.sqrt(2)), name=f"Conv_{i}")(x))
        x = x.reshape((x.shape[0], -1))
        for h in self.hidden:
            x = nn.relu(nn.Dense(h, kernel_init=_ortho(np.sqrt(2)))(x))
        return x


class ResBlock(nn.Module):
    channels: int

    @nn.compact
    def __call__(self, x):
        y = nn.Conv(self.channels, (3, 3), padding="SAME", kernel_init=nn.initializers.xavier_uniform())(nn.relu(x))
        y = nn.Conv(self.channels, (3, 3), padding="SAME", kernel_init=nn.initializers.xavier_uniform())(nn.relu(y))
        return x + y


class ImpalaTorso(nn.Module):
    """IMPALA ResNet as in the DrAC/IDAAC code: stages [16, 32, 32], each conv + maxpool + 2 blocks,
    then ReLU -> Dense(256) -> ReLU. Images are scaled by ``scale`` (1/255 for uint8 pixels)."""

    channels: Sequence[int] = (16, 32, 32)
    hidden: int = 256
    scale: float = 1.0 / 255.0

    @nn.compact
    def __call__(self, x):
        x = x.astype(jnp.float32) * self.scale
        for c in self.channels:
            x = nn.Conv(c, (3, 3), padding="SAME", kernel_init=nn.initializers.xavier_uniform())(x)
            x = nn.max_pool(x, (3, 3), strides=(2, 2), padding="SAME")
            x = ResBlock(c)(x)
            x = ResBlock(c)(x)
        x = nn.relu(x.reshape((x.shape[0], -1)))
        return nn.relu(nn.Dense(self.hidden, kernel_init=_ortho(np.sqrt(2)))(x))


def make_torso(name: str, hidden: Sequence[int], activation: str, obs_scale: float | None) -> nn.Module:
    if name == "mlp":
        return MLPTorso(tuple(hidden), activation)
    if name == "minigrid":
        return MiniGridTorso(hidden=tuple(hidden), scale=1.0 if obs_scale is None else obs_scale)
    if name == "impala":
        return ImpalaTorso(hidden=hidden[-1] if hidden else 256, scale=1 / 255 if obs_scale is None else obs_scale)
    raise ValueError(f"unknown torso {name!r}; valid: {', '.join(TORSOS)}")


def _torch_uniform(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
    """PyTorch's ``nn.LSTM`` weight draw: U(-1/sqrt(H), 1/sqrt(H)) for width ``H`` (the last axis here)."""
    k = 1.0 / np.sqrt(shape[-1])
    return jax.random.uniform(key, shape, dtype, -k, k)


def _torch_bias(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
    """PyTorch's LSTM has two biases per gate (``b_ih``, ``b_hh``), each drawn as its weights; flax's cell has one,
    which enters the gates as their sum does, so it starts as the sum of two such draws."""
    k1, k2 = jax.random.split(key)
    return _torch_uniform(k1, shape, dtype) + _torch_uniform(k2, shape, dtype)


def lstm_initialisers(kind: str) -> dict[str, Callable]:
    """The LSTM cell's ``kernel_init``, ``recurrent_kernel_init`` and ``bias_init`` for ``rnn_init``: flax's
    ``OptimizedLSTMCell`` defaults, or PyTorch's ``nn.LSTM`` (the RIDE code's policy core)."""
    if kind not in RNN_INITS:
        raise ValueError(f"unknown rnn_init {kind!r}; valid: {', '.join(RNN_INITS)}")
    cell = nn.OptimizedLSTMCell
    if kind == "flax":
        return {"kernel_init": cell.kernel_init, "recurrent_kernel_init": cell.recurrent_kernel_init,
                "bias_init": cell.bias_init}
    return {"kernel_init": _torch_uniform, "recurrent_kernel_init": _torch_uniform, "bias_init": _torch_bias}


class Recurrent(nn.Module):
    """``layers`` stacked LSTM/GRU cells of width ``size`` (layer i feeds its output to layer
    i + 1); every layer's carry is zeroed where ``reset`` is true.

    The carry is one cell's carry for a single layer (as before stacking existed), else a tuple
    with one cell carry per layer; see :func:`zero_carry`.
    """

    cell: str
    size: int
    layers: int = 1
    own_backward: bool = True  # the unroll's gradient by _lstm_scan_bwd; False: autodiff of the scan (benchmarks)
    initialisers: str = "flax"  # the LSTM's: see lstm_initialisers (``init`` is flax's method)

    @nn.compact
    def __call__(self, carry, x, reset, sequence: bool = False):
        """One step (``x``: ``[n, d]``, ``reset``: ``[n]``), or with ``sequence`` (LSTM only) a ``[T, n, d]`` unroll
        done layer by layer: each layer's input projection runs once on all ``T * n`` inputs (one large matmul,
        and one weight gradient), and only the recurrent projection is scanned over time. Same parameters and,
        up to float rounding, the same outputs as the one-step call scanned over time."""
        if self.layers > 1 and (not isinstance(carry, tuple) or len(carry) != self.layers):
            raise ValueError(f"a {self.layers}-layer recurrent core needs a tuple of {self.layers} layer carries")
        if sequence:
            if self.cell != "lstm":
                raise ValueError("Recurrent(sequence=True) is the LSTM's; scan the one-step call for a GRU")
            scan = _lstm_scan if self.own_backward else lambda *a: _lstm_scan_fwd(*a)[0]
            new = []
            for i, layer_carry in enumerate(carry if self.layers > 1 else (carry,)):
                params = _LSTMParams(self.size, self.initialisers, name=f"OptimizedLSTMCell_{i}")
                w_in, w_rec, bias = params(x, layer_carry[1])
                layer_carry, x = scan(layer_carry, x @ w_in, reset, w_rec, bias)
                new.append(layer_carry)
            return (tuple(new) if self.layers > 1 else new[0]), x
        carry = jax.tree_util.tree_map(lambda c: jnp.where(reset[:, None], 0.0, c), carry)
        if self.cell == "lstm":
            cls = lambda size: nn.OptimizedLSTMCell(size, **lstm_initialisers(self.initialisers))
        elif self.initialisers != "flax":
            raise ValueError(f"rnn_init={self.initialisers!r} is the LSTM's; a GRU takes flax's initialisers")
        else:
            cls = nn.GRUCell
        if self.layers == 1:
            return cls(self.size)(carry, x)
        new = []
        for c in carry:
            c, x = cls(self.size)(c, x)
            new.append(c)
        return tuple(new), x


class _LSTMParams(nn.Module):
    """The parameters of one ``nn.OptimizedLSTMCell``, made as that cell makes them (flax's ``DenseParams``, with the
    cell's names and the initialisers of ``initialisers``), fused as it fuses them: input kernel ``[d, 4H]``, recurrent
    kernel ``[H, 4H]`` and bias ``[4H]``, gates in order i, f, g, o. ``x`` and ``h`` only give the widths."""

    features: int
    initialisers: str = "flax"

    @nn.compact
    def __call__(self, x: jax.Array, h: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        ini = lstm_initialisers(self.initialisers)
        w_in = [DenseParams(self.features, use_bias=False, kernel_init=ini["kernel_init"], bias_init=ini["bias_init"],
                            name=f"i{g}")(x)[0] for g in "ifgo"]
        rec = [DenseParams(self.features, use_bias=True, kernel_init=ini["recurrent_kernel_init"],
                           bias_init=ini["bias_init"], name=f"h{g}")(h) for g in "ifgo"]
        return (jnp.concatenate(w_in, -1), jnp.concatenate([k for k, _ in rec], -1),
                jnp.concatenate([b for _, b in rec], -1))


@jax.custom_vjp
def _lstm_scan(carry, x_proj, reset, w_rec, bias):
    """One LSTM layer over ``T`` steps from its input projection ``x_proj`` (``[T, n, 4H]``); its carry is zeroed
    at the steps where ``reset`` (``[T, n]``) is true. The cell's arithmetic, in the same order.

    Its gradient (:func:`_lstm_scan_bwd`) scans back over time for the gates' gradients only and then forms the
    recurrent kernel's gradient as one ``[H, T * n] x [T * n, 4H]`` matmul, where autodiff of the scan adds an
    ``[H, 4H]`` outer product into a carried accumulator at every step."""
    return _lstm_scan_fwd(carry, x_proj, reset, w_rec, bias)[0]


def _lstm_scan_fwd(carry, x_proj, reset, w_rec, bias):
    def step(c_h, inp):
        xp, r = inp
        c_prev, h_prev = (jnp.where(r[:, None], 0.0, v) for v in c_h)
        i, f, g, o = jnp.split(h_prev @ w_rec + bias + xp, 4, axis=-1)
        i, f, g, o = nn.sigmoid(i), nn.sigmoid(f), jnp.tanh(g), nn.sigmoid(o)
        c = f * c_prev + i * g
        tanh_c = jnp.tanh(c)
        h = o * tanh_c
        return (c, h), (h, (c_prev, h_prev, i, f, g, o, tanh_c))

    carry, (hs, saved) = jax.lax.scan(step, carry, (x_proj, reset))
    return (carry, hs), (saved, reset, w_rec)


def _lstm_scan_bwd(residuals, cotangents):
    """Gradients of :func:`_lstm_scan` for its carry, ``x_proj``, ``w_rec`` and ``bias`` (none for ``reset``)."""
    (c_prev, h_prev, i, f, g, o, tanh_c), reset, w_rec = residuals
    (dc_last, dh_last), dhs = cotangents
    w_t = w_rec.T

    def step(dc_dh, inp):
        dc, dh = dc_dh
        dh_out, c_prev, r, i, f, g, o, tanh_c = inp
        dh = dh + dh_out
        dc = dc + dh * o * (1.0 - tanh_c ** 2)
        dz = jnp.concatenate([dc * g * i * (1.0 - i), dc * c_prev * f * (1.0 - f), dc * i * (1.0 - g ** 2),
                              dh * tanh_c * o * (1.0 - o)], -1)
        dc_prev, dh_prev = (jnp.where(r[:, None], 0.0, v) for v in (dc * f, dz @ w_t))
        return (dc_prev, dh_prev), dz

    (dc0, dh0), dz = jax.lax.scan(step, (dc_last, dh_last), (dhs, c_prev, reset, i, f, g, o, tanh_c), reverse=True)
    return (dc0, dh0), dz, None, jnp.einsum("tnh,tnk->hk", h_prev, dz), dz.sum((0, 1))


_lstm_scan.defvjp(_lstm_scan_fwd, _lstm_scan_bwd)


def zero_carry(cell: str, batch: int, size: int, layers: int = 1) -> Any:
    """Zero carry: ``()`` without a cell, one cell's carry for one layer, else a tuple per layer."""
    if cell == "none":
        return ()
    if layers > 1:
        return tuple(zero_carry(cell, batch, size) for _ in range(layers))
    if cell == "lstm":
        return (jnp.zeros((batch, size)), jnp.zeros((batch, size)))
    return jnp.zeros((batch, size))


class PolicyHead(nn.Module):
    num_outputs: int
    continuous: bool
    init_scale: float = 0.01

    @nn.compact
    def __call__(self, h):
        out = nn.Dense(self.num_outputs, kernel_init=_ortho(self.init_scale))(h)
        if self.continuous:
            log_std = self.param("log_std", nn.initializers.zeros, (self.num_outputs,))
            return (out, jnp.broadcast_to(log_std, out.shape))
        return out


class Body(nn.Module):
    """torso -> optional recurrent core -> (features, policy params and/or value)."""

    torso: nn.Module
    cell: str
    rnn_size: int
    num_outputs: int
    continuous: bool
    policy: bool = True
    value: bool = True
    rnn_layers: int = 1
    policy_init: float = 0.01
    rnn_init: str = "flax"

    @nn.compact
    def __call__(self, carry, obs, reset, sequence: bool = False):
        """One step (``obs``: ``[n, ...]``), or with ``sequence`` a whole ``[T, n, ...]`` unroll: the
        torso and heads then run once on all ``T * n`` observations and only the recurrent core is
        scanned over time (for an LSTM, only its recurrent projection: see :class:`Recurrent`), so a
        long unroll is not ``T`` sequential torso calls. Both paths share the same parameters."""
        if sequence:
            h = self.torso(obs.reshape((-1,) + obs.shape[2:]))
            h = h.reshape(obs.shape[:2] + h.shape[1:])
        else:
            h = self.torso(obs)
        if self.cell == "lstm":
            carry, h = Recurrent(self.cell, self.rnn_size, self.rnn_layers, initialisers=self.rnn_init,
                                 name="Recurrent_0")(carry, h, reset, sequence)
        elif self.cell != "none":
            scanned = nn.scan(Recurrent, variable_broadcast="params", split_rngs={"params": False})
            core = scanned if sequence else Recurrent
            carry, h = core(self.cell, self.rnn_size, self.rnn_layers, initialisers=self.rnn_init, name="Recurrent_0")(
                carry, h, reset)
        pi = PolicyHead(self.num_outputs, self.continuous, self.policy_init)(h) if self.policy else None
        v = nn.Dense(1, kernel_init=_ortho(1.0))(h)[..., 0] if self.value else None
        return carry, pi, v, h


@dataclass(frozen=True)
class NetConfig:
    torso: str = "mlp"
    hidden: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    cell: str = "none"
    rnn_size: int = 128
    separate: bool = False
    obs_scale: float | None = None
    rnn_layers: int = 1  # stacked recurrent layers (last, so positional construction keeps working)
    policy_init: float = 0.01  # the policy head's orthogonal gain
    rnn_init: str = "flax"  # the LSTM's initialisers (lstm_initialisers)


class ActorCritic:
    """Shared or separate actor-critic over any torso; see the module docstring."""

    def __init__(self, cfg: NetConfig, action_space: Discrete | Box):
        if cfg.cell not in CELLS:
            raise ValueError(f"unknown recurrent cell {cfg.cell!r}; valid: {', '.join(CELLS)}")
        if cfg.rnn_layers < 1:
            raise ValueError(f"rnn_layers must be >= 1, got {cfg.rnn_layers}")
        self.cfg = cfg
        self.continuous = isinstance(action_space, Box)
        self.num_outputs = int(np.prod(action_space.shape)) if self.continuous else action_space.n
        self.action_space = action_space
        mk = lambda **kw: Body(
            make_torso(cfg.torso, cfg.hidden, cfg.activation, cfg.obs_scale), cfg.cell, cfg.rnn_size,
            self.num_outputs, self.continuous, rnn_layers=cfg.rnn_layers, policy_init=cfg.policy_init,
            rnn_init=cfg.rnn_init, **kw,
        )
        if cfg.separate:
            self.modules = {"policy": mk(value=False), "value": mk(policy=False)}
        else:
            self.modules = {"agent": mk()}

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(self.modules)

    @property
    def recurrent(self) -> bool:
        return self.cfg.cell != "none"

    def initial_carry(self, batch: int) -> dict[str, Any]:
        return {g: zero_carry(self.cfg.cell, batch, self.cfg.rnn_size, self.cfg.rnn_layers) for g in self.modules}

    def init(self, key: jax.Array, obs: jax.Array) -> dict[str, Any]:
        """``obs``: a batch of example observations."""
        keys = jax.random.split(key, len(self.modules))
        carry = self.initial_carry(obs.shape[0])
        reset = jnp.zeros(obs.shape[0], bool)
        return {g: m.init(k, carry[g], obs, reset) for (g, m), k in zip(self.modules.items(), keys)}

    def apply(self, params, carry, obs, reset, sequence: bool = False) -> tuple[dict[str, Any], NetOutput]:
        """One step; with ``sequence``, a ``[T, n]`` unroll from ``carry`` (outputs ``[T, n, ...]``,
        the carry after the last step), equal to scanning the one-step call over ``T``."""
        new_carry, outs = {}, {}
        for g, m in self.modules.items():
            new_carry[g], *outs[g] = m.apply(params[g], carry[g], obs, reset, sequence)
        if self.cfg.separate:
            pi, _, h = outs["policy"]
            v = outs["value"][1]
        else:
            pi, v, h = outs["agent"]
        return new_carry, NetOutput(pi, v, h)

    def dist(self, dist_params) -> Distribution:
        """The action distribution of a policy output (``NetOutput.dist_params``)."""
        if self.continuous:
            mean, log_std = dist_params
            return DiagGaussian(mean, jnp.exp(log_std))
        return Categorical.from_logits(dist_params)
