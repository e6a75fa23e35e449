"""Networks: the stacked recurrent core (``rnn_layers``) and the RIDE MiniGrid policy net."""

from pathlib import Path

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import tiny

from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
from jaxrl_gen.algos.registry import validate
from jaxrl_gen.config import ConfigError, build
from jaxrl_gen.envs.spaces import Discrete
from jaxrl_gen.networks import ActorCritic, NetConfig, Recurrent, StridedConv3x3, zero_carry
from jaxrl_gen.run import resolve

leaves = jax.tree_util.tree_leaves
shapes = lambda tree: jax.tree_util.tree_map(lambda x: x.shape, tree)
OBS = jnp.linspace(-1.0, 1.0, 2 * 5).reshape(2, 5)


def _net(cell="lstm", layers=None, **kw):
    extra = {} if layers is None else {"rnn_layers": layers}
    return ActorCritic(NetConfig(hidden=(16,), cell=cell, rnn_size=8, **extra, **kw), Discrete(3))


def _bumped(carry):
    """A non-zero carry that differs per layer and per leaf."""
    return jax.tree_util.tree_map(lambda c, i: c + 0.5 * (i + 1),
                                  carry, jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(carry),
                                                                      range(len(leaves(carry)))))


@pytest.mark.parametrize("cell,per_layer", [("lstm", ((2, 8), (2, 8))), ("gru", (2, 8))])
def test_stacked_carry_is_a_tuple_per_layer_and_keeps_its_structure(cell, per_layer):
    net = _net(cell, 3, separate=True)
    carry = net.initial_carry(2)
    assert set(carry) == {"policy", "value"}
    assert shapes(carry["policy"]) == (per_layer,) * 3
    assert shapes(zero_carry(cell, 2, 8, 3)) == (per_layer,) * 3
    params = net.init(jax.random.PRNGKey(0), OBS)
    new, out = net.apply(params, carry, OBS, jnp.zeros(2, bool))
    # same pytree, shapes and dtypes in and out: what lax.scan over the rollout needs
    assert jax.tree_util.tree_structure(new) == jax.tree_util.tree_structure(carry)
    assert shapes(new) == shapes(carry)
    assert out.features.shape == (2, 8) and out.value.shape == (2,)


def test_reset_zeroes_every_layers_carry():
    net = _net("lstm", 2)
    params = net.init(jax.random.PRNGKey(0), OBS)
    zero = net.initial_carry(2)
    bumped = _bumped(zero)
    new_r, out_r = net.apply(params, bumped, OBS, jnp.array([True, False]))
    new_z, out_z = net.apply(params, zero, OBS, jnp.zeros(2, bool))
    for a, b in zip(leaves(new_r), leaves(new_z)):  # every layer, c and h
        np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-7)
        assert not np.allclose(a[1], b[1])
    np.testing.assert_allclose(out_r.value[0], out_z.value[0], rtol=1e-6, atol=1e-7)
    # each layer's carry matters on its own: bump only the second layer
    only_top = (zero["agent"][0], bumped["agent"][1])
    _, out_top = net.apply(params, {"agent": only_top}, OBS, jnp.zeros(2, bool))
    assert not np.allclose(out_top.value, out_z.value)
    _, out_top_r = net.apply(params, {"agent": only_top}, OBS, jnp.ones(2, bool))
    np.testing.assert_allclose(out_top_r.value, out_z.value, rtol=1e-6, atol=1e-7)


def test_one_layer_keeps_the_existing_params_and_carry():
    default, one, two = _net("lstm"), _net("lstm", 1), _net("lstm", 2)
    p_default, p_one, p_two = (n.init(jax.random.PRNGKey(0), OBS) for n in (default, one, two))
    assert jax.tree_util.tree_structure(p_one) == jax.tree_util.tree_structure(p_default)
    assert shapes(p_one) == shapes(p_default)
    # the layout from before stacking existed: one OptimizedLSTMCell under Recurrent_0
    cell = p_one["agent"]["params"]["Recurrent_0"]
    assert set(cell) == {"OptimizedLSTMCell_0"}
    assert shapes(cell["OptimizedLSTMCell_0"]) == {
        **{g: {"kernel": (16, 8)} for g in ("ii", "if", "ig", "io")},
        **{g: {"kernel": (8, 8), "bias": (8,)} for g in ("hi", "hf", "hg", "ho")},
    }
    assert shapes(one.initial_carry(2)) == {"agent": ((2, 8), (2, 8))}
    gru = _net("gru", 1)
    assert set(gru.init(jax.random.PRNGKey(0), OBS)["agent"]["params"]["Recurrent_0"]) == {"GRUCell_0"}
    assert shapes(gru.initial_carry(2)) == {"agent": (2, 8)}
    # two layers: a second cell fed by the first (input width rnn_size), everything else unchanged
    rec2 = p_two["agent"]["params"]["Recurrent_0"]
    assert set(rec2) == {"OptimizedLSTMCell_0", "OptimizedLSTMCell_1"}
    assert shapes(rec2["OptimizedLSTMCell_0"]) == shapes(cell["OptimizedLSTMCell_0"])
    assert shapes(rec2["OptimizedLSTMCell_1"]["ii"]) == {"kernel": (8, 8)}
    rest = lambda p: {k: v for k, v in p["agent"]["params"].items() if k != "Recurrent_0"}
    assert shapes(rest(p_two)) == shapes(rest(p_one))


def test_two_layers_differ_from_one_and_compose_two_cells():
    one, two = _net("lstm", 1), _net("lstm", 2)
    p1, p2 = one.init(jax.random.PRNGKey(0), OBS), two.init(jax.random.PRNGKey(0), OBS)
    reset = jnp.zeros(2, bool)
    _, o1 = one.apply(p1, _bumped(one.initial_carry(2)), OBS, reset)
    _, o2 = two.apply(p2, _bumped(two.initial_carry(2)), OBS, reset)
    assert not np.allclose(o1.value, o2.value) and not np.allclose(o1.features, o2.features)
    # the stacked core equals two cells applied by hand, layer 0's output feeding layer 1
    x = jax.random.normal(jax.random.PRNGKey(1), (2, 16))
    carry = _bumped(zero_carry("lstm", 2, 8, 2))
    rec = Recurrent("lstm", 8, 2)
    rp = rec.init(jax.random.PRNGKey(2), carry, x, reset)
    got_carry, got = rec.apply(rp, carry, x, reset)
    cell = nn.OptimizedLSTMCell(8)
    k0, h = cell.apply({"params": rp["params"]["OptimizedLSTMCell_0"]}, carry[0], x)
    k1, h = cell.apply({"params": rp["params"]["OptimizedLSTMCell_1"]}, carry[1], h)
    np.testing.assert_allclose(got, h, rtol=1e-5, atol=1e-6)
    for a, b in zip(leaves(got_carry), leaves((k0, k1))):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("cell,layers,separate", [("lstm", 2, True), ("gru", 1, False), ("lstm", 1, False)])
def test_sequence_apply_equals_scanned_steps(cell, layers, separate):
    """``apply(..., sequence=True)`` (torso and heads batched over T * n, only the core scanned) gives
    the one-step call scanned over time: outputs, final carry and gradients, with resets mid-sequence."""
    net = _net(cell, layers, separate=separate)
    params = net.init(jax.random.PRNGKey(0), OBS)
    T, n = 6, 2
    obs = jax.random.normal(jax.random.PRNGKey(3), (T, n, 5))
    reset = jnp.zeros((T, n), bool).at[2, 0].set(True).at[4, 1].set(True)
    carry0 = _bumped(net.initial_carry(n))

    def stepped(p):
        def step(c, x):
            return net.apply(p, c, *x)
        return jax.lax.scan(step, carry0, (obs, reset))

    def batched(p):
        return net.apply(p, carry0, obs, reset, sequence=True)

    (c1, o1), (c2, o2) = stepped(params), batched(params)
    assert o2.value.shape == (T, n) and o2.dist_params.shape == (T, n, 3)
    for a, b in zip(leaves((c1, o1)), leaves((c2, o2))):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    loss = lambda f: lambda p: (f(p)[1].value ** 2).sum() + f(p)[1].dist_params.sum()
    for a, b in zip(leaves(jax.grad(loss(stepped))(params)), leaves(jax.grad(loss(batched))(params))):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_ride_minigrid_policy_net_shapes():
    """RIDE's MiniGrid net: 3 x [conv 3x3 s2 p1, ELU] (7 -> 4 -> 2 -> 1, 32 channels) on raw ints,
    2 x Dense(1024) ReLU, 2-layer LSTM(1024), policy Dense(7), value Dense(1). Shapes only."""
    net = ActorCritic(NetConfig(torso="minigrid", hidden=(1024, 1024), activation="relu", cell="lstm",
                                rnn_size=1024, rnn_layers=2), Discrete(7))
    obs = jax.ShapeDtypeStruct((2, 7, 7, 3), jnp.uint8)
    p = shapes(jax.eval_shape(net.init, jax.random.PRNGKey(0), obs))["agent"]["params"]
    torso = p["torso"]
    assert [torso[f"Conv_{i}"]["kernel"] for i in range(3)] == [(3, 3, 3, 32), (3, 3, 32, 32), (3, 3, 32, 32)]
    assert torso["Dense_0"]["kernel"] == (32, 1024)  # 1 x 1 x 32 after the convs
    assert torso["Dense_1"]["kernel"] == (1024, 1024)
    rec = p["Recurrent_0"]
    assert set(rec) == {"OptimizedLSTMCell_0", "OptimizedLSTMCell_1"}
    assert rec["OptimizedLSTMCell_1"]["ii"]["kernel"] == (1024, 1024)
    assert p["PolicyHead_0"]["Dense_0"]["kernel"] == (1024, 7) and p["Dense_0"]["kernel"] == (1024, 1)
    out = jax.eval_shape(lambda q, o: net.apply(q, net.initial_carry(2), o, jnp.zeros(2, bool)),
                         jax.eval_shape(net.init, jax.random.PRNGKey(0), obs), obs)
    assert out[1].dist_params.shape == (2, 7) and shapes(out[0]) == {"agent": (((2, 1024),) * 2,) * 2}


def test_rnn_layers_config_validation():
    assert build({"rnn_layers": "2"}).rnn_layers == 2
    validate(tiny("ppo-lstm", rnn_layers=3))
    for bad in (0, -1):
        with pytest.raises(ConfigError, match="rnn_layers.*>= 1"):
            validate(tiny("ppo-lstm", rnn_layers=bad))
    with pytest.raises(ConfigError, match="rnn_layers"):
        build({"rnn_layers": 1.5})


def test_ppo_lstm_two_layers_trains_and_replays_sequences():
    cfg = tiny("ppo-lstm", rnn_layers=2, rnn_size=8, env_options={"max_steps": 3})
    trainer = Trainer(cfg)
    hp1 = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
    assert shapes(s.carry) == {"agent": (((4, 8), (4, 8)),) * 2}

    # the loss's sequence forward from the stored carry0 reproduces the acting-time values
    @jax.jit
    def replay(s):
        _, traj = trainer._rollout(s, hp1)
        return traj, trainer._forward(s.params, traj, traj["obs"])

    traj, out = replay(s)
    assert shapes(traj["carry0"]) == shapes(s.carry)
    assert np.asarray(traj["reset"])[1:].any()
    np.testing.assert_allclose(out.value, traj["value"], rtol=1e-5, atol=1e-6)

    step = jax.jit(trainer.update_step)
    s1, m1 = step(s, hp1, jnp.int32(0))
    s2, m2 = step(s1, hp1, jnp.int32(1))
    for m in (m1, m2):
        for k in ("loss/policy", "loss/value", "loss/entropy"):
            assert np.isfinite(m[k]), k
    assert all(np.isfinite(x).all() for x in leaves((s2.params, s2.carry)))
    assert any(not np.allclose(a, b) for a, b in zip(leaves(s2.params), leaves(s.params)))
    assert any(np.abs(x).sum() > 0 for x in leaves(s2.carry["agent"][1]))  # the top layer's carry is live


@pytest.mark.parametrize("hw", [(7, 7), (4, 4), (2, 2), (1, 1), (5, 8)])
def test_strided_conv_is_flax_conv_with_the_same_params(hw):
    """The slice-and-matmul 3x3 stride-2 conv computes nn.Conv(k=3, s=2, p=1), values and grads."""
    x = jax.random.normal(jax.random.PRNGKey(1), (3, *hw, 4))
    ours, ref = StridedConv3x3(6), nn.Conv(6, (3, 3), strides=(2, 2), padding=1)
    params = ours.init(jax.random.PRNGKey(0), x)
    params = jax.tree_util.tree_map(lambda p: p + jax.random.normal(jax.random.PRNGKey(2), p.shape), params)
    assert shapes(params) == shapes(ref.init(jax.random.PRNGKey(0), x))
    np.testing.assert_allclose(ours.apply(params, x), ref.apply(params, x), rtol=1e-5, atol=1e-5)
    loss = lambda m: (lambda p: jnp.sin(m.apply(p, x)).sum())
    for a, b in zip(leaves(jax.grad(loss(ours))(params)), leaves(jax.grad(loss(ref))(params))):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("layers", [1, 2])
def test_lstm_unroll_declares_the_cells_parameters(layers):
    """The unroll (``sequence=True``) reads the cells' parameters by name; initialised through it, the core
    gets the very tree, and values, that the one-step call makes."""
    rec = Recurrent("lstm", 8, layers)
    carry = zero_carry("lstm", 2, 8, layers)
    step = rec.init(jax.random.PRNGKey(0), carry, jnp.ones((2, 5)), jnp.zeros(2, bool))
    unroll = rec.init(jax.random.PRNGKey(0), carry, jnp.ones((3, 2, 5)), jnp.zeros((3, 2), bool), True)
    assert jax.tree_util.tree_structure(step) == jax.tree_util.tree_structure(unroll)
    for a, b in zip(leaves(step), leaves(unroll)):
        np.testing.assert_array_equal(a, b)


def test_lstm_unroll_gradient_matches_autodiff_of_the_cell():
    """The unroll's own backward pass (gates' gradients scanned back, the recurrent kernel's gradient as one matmul
    after the scan) gives autodiff's gradients of the plain scanned cell: for the initial carry, the input
    projection, the recurrent kernel and the bias, with resets mid-sequence and a loss on the final carry too."""
    from jaxrl_gen.networks import _lstm_scan

    T, n, H = 7, 3, 4
    ks = jax.random.split(jax.random.PRNGKey(5), 5)
    carry = (jax.random.normal(ks[0], (n, H)), jax.random.normal(ks[1], (n, H)))
    xp = jax.random.normal(ks[2], (T, n, 4 * H))
    w = jax.random.normal(ks[3], (H, 4 * H)) * 0.5
    b = jax.random.normal(ks[4], (4 * H,))
    reset = jnp.zeros((T, n), bool).at[0, 2].set(True).at[3, 0].set(True).at[5, 1].set(True)

    def plain(carry, xp, w, b):
        def step(c_h, inp):
            x, r = inp
            c, h = (jnp.where(r[:, None], 0.0, v) for v in c_h)
            i, f, g, o = jnp.split(h @ w + b + x, 4, axis=-1)
            c = nn.sigmoid(f) * c + nn.sigmoid(i) * jnp.tanh(g)
            h = nn.sigmoid(o) * jnp.tanh(c)
            return (c, h), h
        return jax.lax.scan(step, carry, (xp, reset))

    weights = jax.random.normal(jax.random.PRNGKey(9), (T, n, H))

    def loss(f):
        def go(carry, xp, w, b):
            (c, h), hs = f(carry, xp, w, b)
            return (hs * weights).sum() + (c ** 2).sum() + 0.5 * h.sum()
        return go

    custom = lambda carry, xp, w, b: _lstm_scan(carry, xp, reset, w, b)
    for a, b_ in zip(leaves(custom(carry, xp, w, b)), leaves(plain(carry, xp, w, b))):
        np.testing.assert_allclose(a, b_, rtol=1e-6, atol=1e-6)
    got = jax.jit(jax.grad(loss(custom), argnums=(0, 1, 2, 3)))(carry, xp, w, b)
    want = jax.grad(loss(plain), argnums=(0, 1, 2, 3))(carry, xp, w, b)
    for a, b_ in zip(leaves(got), leaves(want)):
        np.testing.assert_allclose(a, b_, rtol=1e-5, atol=1e-5)
    assert float(jnp.abs(got[0][0][2]).max()) == 0.0  # the env reset at step 0 cuts the initial carry off
    vg = jax.vmap(jax.grad(loss(custom), argnums=2), in_axes=(None, None, 0, None))(carry, xp, jnp.stack([w, 2 * w]), b)
    np.testing.assert_allclose(vg[1], jax.grad(loss(plain), argnums=2)(carry, xp, 2 * w, b), rtol=1e-5, atol=1e-5)


def test_lstm_bench_suite_times_the_three_cores(tmp_path):
    """``python -m jaxrl_gen.bench --suites lstm`` writes one row per way of differentiating the core."""
    import json

    from jaxrl_gen import bench

    out = tmp_path / "b.json"
    assert bench.main(["--suites", "lstm", "--explore-num-envs", "2", "--lstm-size", "8", "--lstm-steps", "5",
                       "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["task"].removeprefix("LSTM 2x8 ") for r in rows] == ["cell scanned", "unroll, autodiff", "unroll, own backward"]
    assert all(r["steps_per_s"] > 0 and r["num_envs"] == 2 for r in rows)


@pytest.mark.slow
def test_explore_bench_times_training_and_acting(tmp_path):
    """The explore suite: the config's bonus, no bonus, the bonus's rollouts alone and the env alone, one row each."""
    import json

    from jaxrl_gen import bench

    cfg = tmp_path / "tiny.toml"
    cfg.write_text('env = "MultiRoom-N2-S4"\nbonus = "count"\ntorso = "mlp"\nhidden = [8]\nnum_steps = 4\nnum_minibatches = 1\nnum_epochs = 1\n')
    out = tmp_path / "b.json"
    assert bench.main(["--suites", "explore", "--explore-configs", str(cfg), "--explore-num-envs", "2",
                       "--train-updates", "1", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["task"].split(" ", 1)[1] for r in rows] == ["ppo+count x1", "ppo+count acting only", "ppo+none x1",
                                                         "env alone"]
    assert all(r["steps_per_s"] > 0 for r in rows)


@pytest.mark.parametrize("gain", [0.01, 1.0])
def test_policy_head_starts_orthogonal_with_the_configured_gain(gain):
    """``policy_init``: 0.01 (default) starts the policy near uniform; 1 is the RIDE code's policy layer."""
    net = _net(policy_init=gain)
    w = np.asarray(net.init(jax.random.PRNGKey(0), OBS)["agent"]["params"]["PolicyHead_0"]["Dense_0"]["kernel"])
    np.testing.assert_allclose(w.T @ w, gain**2 * np.eye(w.shape[1]), atol=1e-5 * max(gain**2, 1e-2))
    with pytest.raises(ConfigError, match="policy_init"):
        validate(tiny(policy_init=0.0))


def test_the_thesis_impala_learner_starts_and_ends_episodes_as_the_ride_code():
    root = Path(__file__).parent.parent / "experiments" / "ride"
    for name in ("learner-impala.toml", "MultiRoom-N12-S10.toml", "MultiRoom-N7-S4-icm-own.toml"):
        cfg = resolve(["--config", str(root / name)])[0]
        assert (cfg.policy_init, cfg.rnn_init, cfg.truncation_bootstrap) == (1.0, "torch", 0.0), name


@pytest.mark.parametrize("init", ["flax", "torch"])
def test_lstm_initialisers_are_flaxs_or_pytorchs_in_both_unroll_paths(init):
    """``rnn_init``: flax's cell (LeCun normal inputs, orthogonal recurrent kernels, zero biases) or PyTorch's
    ``nn.LSTM`` as the RIDE code's (every weight U(-1/sqrt(H), 1/sqrt(H)), each bias the sum of two such draws).
    The one-step and the sequence paths make the same parameters from the same key."""
    size, d = 64, 32
    core = Recurrent("lstm", size, 2, initialisers=init)
    carry = zero_carry("lstm", 3, size, 2)
    x = jnp.ones((5, 3, d))
    seq = core.init(jax.random.PRNGKey(1), carry, x, jnp.zeros((5, 3), bool), sequence=True)
    step = core.init(jax.random.PRNGKey(1), carry, x[0], jnp.zeros(3, bool))
    assert jax.tree_util.tree_structure(seq) == jax.tree_util.tree_structure(step)
    for a, b in zip(jax.tree_util.tree_leaves(seq), jax.tree_util.tree_leaves(step)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    k = 1 / np.sqrt(size)
    for layer in seq["params"].values():
        for gate in "ifgo":
            w_in, rec = np.asarray(layer[f"i{gate}"]["kernel"]), layer[f"h{gate}"]
            w_rec, bias = np.asarray(rec["kernel"]), np.asarray(rec["bias"])
            if init == "flax":
                np.testing.assert_allclose(w_rec.T @ w_rec, np.eye(size), atol=1e-5)
                assert not bias.any()
                np.testing.assert_allclose(w_in.std(), 1 / np.sqrt(w_in.shape[0]), rtol=0.1)
            else:
                for w in (w_in, w_rec):
                    assert np.abs(w).max() <= k
                    np.testing.assert_allclose(w.std(), k / np.sqrt(3), rtol=0.1)
                assert np.abs(bias).max() <= 2 * k and np.abs(bias).max() > k / 2
                np.testing.assert_allclose(bias.std(), k * np.sqrt(2 / 3), rtol=0.3)


def test_rnn_init_is_validated_before_any_compile():
    with pytest.raises(ConfigError, match="flax, torch"):
        validate(tiny(rnn_init="pytorch"))
    with pytest.raises(ConfigError, match="rnn_init"):
        validate(tiny(rnn_init="torch"))
    validate(tiny(rnn_init="torch", cell="lstm", rnn_size=8))
