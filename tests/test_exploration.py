"""Exploration bonuses (RIDE, Count, RND, ICM, ablations): counts against a Python-dict reference on
recorded episodes, each reward against a hand computation, the RL loss never reaching the
bonus models, every method training without NaN, and the ablations changing only what they name."""

from __future__ import annotations

import types
from collections import defaultdict

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_gen.algos import exploration as X
from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
from jaxrl_gen.algos.plugins import Transition
from jaxrl_gen.algos.registry import config_for
from jaxrl_gen.envs import registry
from jaxrl_gen.envs.wrappers import AutoReset, LevelSet, VecEnv


def _record(task: str, num_envs: int = 4, steps: int = 120, seed: int = 0):
    """Random play with auto-reset: per step the full-state encoding of the next state (the final
    one where the episode ended), its hashed key and ``done``."""
    env, params = registry.make(task)
    venv = VecEnv(AutoReset(env, LevelSet(0, 0)), num_envs)
    full = jax.vmap(env.full_obs)

    def body(carry, key):
        state = carry
        k_a, k_s = jax.random.split(key)
        a = jax.random.randint(k_a, (num_envs,), 0, 7)
        _, state, _, term, trunc, info = venv.step(k_s, state, a, params)
        enc = full(X.base_state(info["final_state"]))
        return state, (enc, X.hash_keys(enc), term | trunc)

    @jax.jit
    def run(key):
        _, state = venv.reset(key, params)
        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    enc, keys, done = run(jax.random.PRNGKey(seed))
    return np.asarray(enc), keys, done


@pytest.fixture(scope="module")
def recorded():
    # MultiRoom-N2-S4 (40-step episodes: many resets) and KeyCorridor (doors, keys, pickups)
    return [_record("MultiRoom-N2-S4", steps=160), _record("KeyCorridorS3R1", steps=300, seed=1)]


@pytest.mark.xdist_group("recorded")
def test_state_keys_are_exact_on_recorded_episodes(recorded):
    for enc, keys, _ in recorded:
        by_state = {}
        for b, k in zip(enc.reshape(-1, *enc.shape[2:]), np.asarray(keys).reshape(-1, 2)):
            by_state.setdefault(b.tobytes(), set()).add(tuple(k))
        assert all(len(v) == 1 for v in by_state.values())  # equal states, equal keys
        assert len({next(iter(v)) for v in by_state.values()}) == len(by_state)  # no collisions
        assert len(by_state) > 30


@pytest.mark.xdist_group("recorded")
def test_episodic_counts_match_a_dict_reference(recorded):
    for enc, keys, done in recorded:
        T, N = done.shape
        rows = T + 1
        visit = jax.jit(X.episodic_visit)
        table = X.episodic_init(N, rows)
        got_n, got_distinct = [], []
        for t in range(T):
            table, n, distinct = visit(table, keys[t], done[t])
            got_n.append(np.asarray(n))
            got_distinct.append(np.asarray(distinct))
        dicts = [defaultdict(int) for _ in range(N)]
        for t in range(T):
            for i in range(N):
                k = enc[t, i].tobytes()
                dicts[i][k] += 1
                assert got_n[t][i] == dicts[i][k], (t, i)
                assert got_distinct[t][i] == len(dicts[i])
                if done[t, i]:
                    dicts[i] = defaultdict(int)
        assert int(np.asarray(done).sum()) >= 4  # episodes did end (and the tables were cleared)


@pytest.mark.xdist_group("recorded")
def test_lifetime_counts_match_a_direct_mapped_reference(recorded):
    """A dict of bucket -> (tag, count), where a visit by another state evicts the bucket's state."""
    enc, keys, done = recorded[0]
    bits = 7  # small on purpose: states share buckets, evict each other and come back
    table = X.global_init(bits)
    visit = jax.jit(X.global_visit)
    ref: dict[int, tuple[int, int]] = {}
    exact, seen, clashes, evicted_back = defaultdict(int), [], 0, 0
    for t in range(done.shape[0]):
        table, n, clash = visit(table, keys[t])
        k = np.asarray(keys[t])
        buckets = (k[:, 0] >> (32 - bits)).astype(np.int64)
        before = dict(ref)
        tags_of = defaultdict(list)
        for b, tag in zip(buckets, k[:, 1]):
            tags_of[b].append(int(tag))
        for b, tags in tags_of.items():
            tag0, c0 = before.get(b, (0, 0))
            hit = c0 == 0 or all(tag == tag0 for tag in tags)
            ref[b] = (max(tags), (c0 if hit else 0) + len(tags))
        for i, (b, tag) in enumerate(zip(buckets, k[:, 1])):
            e = enc[t, i].tobytes()
            exact[e] += 1
            assert int(n[i]) == ref[b][1]
            assert bool(clash[i]) == (b in before and before[b][1] > 0 and before[b][0] != tag)
            clashes += bool(clash[i])
            evicted_back += bool(clash[i]) and exact[e] > 1
            seen.append((int(n[i]), exact[e], len(set(tags_of[b])) == 1))
    assert clashes > 0 and evicted_back > 0  # the reference's eviction path was exercised
    # a count never includes another state's visits, but for two states in one bucket in one step
    assert all(n <= e for n, e, alone in seen if alone)
    assert np.mean([n == e for n, e, _ in seen]) > 0.5


def test_lifetime_mask_leaves_the_table_alone():
    keys = jnp.array([[5 << 28, 1], [5 << 28, 2], [9 << 28, 3]], jnp.uint32)
    table = X.global_init(4)
    t1, n, _ = X.global_visit(table, keys, jnp.array([True, False, True]))
    t2, m, _ = X.global_visit(table, keys[jnp.array([0, 2])])
    assert np.array_equal(t1["counts"], t2["counts"]) and np.array_equal(t1["tags"], t2["tags"])
    assert np.asarray(n)[[0, 2]].tolist() == np.asarray(m).tolist() == [1, 1]
    t3, n3, c3 = X.global_visit(t1, keys[1:2])  # another state in bucket 5: evicts, counts from 1
    assert int(n3[0]) == 1 and bool(c3[0]) and int(t3["tags"][5]) == 2


def test_episodic_counts_by_hand():
    a, b = jnp.array([[1, 2]], jnp.uint32), jnp.array([[3, 4]], jnp.uint32)
    table = X.episodic_init(1, 4)
    ns, distinct = [], []
    for k, d in ((a, False), (b, False), (a, True), (a, False)):
        table, n, size = X.episodic_visit(table, k, jnp.array([d]))
        ns.append(int(n[0]))
        distinct.append(int(size[0]))
    assert ns == [1, 1, 2, 1]  # the table is cleared after the episode's last step
    assert distinct == [1, 2, 2, 1]


# ------------------------------------------------------------------ rewards by hand
@pytest.fixture(scope="module")
def minigrid_batch():
    """Three MiniGrid transitions (T=3, N=1) from a real level, one of them a no-op ``drop``."""
    env, params = registry.make("MultiRoom-N2-S4")
    obs, state = jax.jit(env.reset_to_level)(jnp.int32(3), params)
    actions = [0, 4, 1]  # left, drop (nothing carried: no change), right
    obs_l, next_l = [], []
    step = jax.jit(env.step)
    for a in actions:
        nxt, state, *_ = step(jax.random.PRNGKey(0), state, jnp.int32(a), params)
        obs_l.append(obs)
        next_l.append(nxt)
        obs = nxt
    traj = {"raw_obs": jnp.stack(obs_l)[:, None], "next_obs": jnp.stack(next_l)[:, None],
            "action": jnp.array(actions)[:, None], "done": jnp.zeros((3, 1), bool)}
    return env, params, traj


def _module(kind, env, params, obs):
    m = X.ExplorationBonus(kind, env, params, count_table_bits=8)
    return m, jax.jit(m.init, static_argnums=2)(jax.random.PRNGKey(7), obs[0], m.num_actions)


@pytest.mark.xdist_group("minigrid_batch")
def test_rewards_by_hand(minigrid_batch):
    env, params, traj = minigrid_batch
    counts = jnp.array([[1.0], [1.0], [4.0]])
    traj = {**traj, "intrinsic": {}}
    rewards = {}
    for kind in ("ride", "no_episodic_counts", "only_episodic_counts", "icm", "rnd", "count"):
        m, st = _module(kind, env, params, traj["raw_obs"])
        tr = {**traj, "intrinsic": {kind: {"episodic_count": counts, "count": 2 * counts}}}
        rewards[kind] = np.asarray(jax.jit(m.reward)(st, tr))[:, 0]
        p = st.get("params")
        emb = lambda q, o: X.StateEmbedding().apply(q, o[:, 0])
        if kind in ("ride", "no_episodic_counts", "icm"):
            phi, phi_next = np.asarray(emb(p["embed"], traj["raw_obs"])), np.asarray(emb(p["embed"], traj["next_obs"]))
            impact = np.linalg.norm(phi_next - phi, axis=-1)
            if kind == "ride":
                np.testing.assert_allclose(rewards[kind], impact / np.array([1, 1, 2]), rtol=1e-5)
                # the update logs the reward's two factors: the mean impact and the mean 1/sqrt(N_ep)
                feats = {**tr["intrinsic"][kind], "distinct": jnp.ones((3, 1), jnp.int32)}
                hp = types.SimpleNamespace(coefs={})
                _, met = jax.jit(lambda s, t, k: m.update(s, t, hp, k))(
                    st, {**tr, "intrinsic": {kind: feats}, "int_reward": {kind: jnp.asarray(rewards[kind])[:, None]}},
                    jax.random.PRNGKey(0))
                np.testing.assert_allclose(float(met["impact"]), impact.mean(), rtol=1e-5)
                np.testing.assert_allclose(float(met["episodic_factor"]), np.mean([1, 1, 0.5]), rtol=1e-6)
            elif kind == "no_episodic_counts":
                np.testing.assert_allclose(rewards[kind], impact, rtol=1e-5)
            else:
                pred = X.ForwardModel(phi.shape[-1], 7).apply(p["forward"], phi, traj["action"][:, 0])
                np.testing.assert_allclose(rewards[kind], np.linalg.norm(pred - phi_next, axis=-1), rtol=1e-5)
        if kind == "rnd":
            err = emb(p["predictor"], traj["next_obs"]) - emb(st["target"], traj["next_obs"])
            np.testing.assert_allclose(rewards[kind], np.linalg.norm(err, axis=-1), rtol=1e-5)
    np.testing.assert_allclose(rewards["only_episodic_counts"], [1, 1, 0.5])
    np.testing.assert_allclose(rewards["count"], 1 / np.sqrt([2, 2, 8]), rtol=1e-6)
    # the no-op drop leaves the view unchanged: no impact, whatever the embedding
    assert rewards["ride"][1] == 0.0 and rewards["ride"][0] > 0
    # the ablations are the two factors of RIDE
    np.testing.assert_allclose(rewards["ride"], rewards["no_episodic_counts"] * rewards["only_episodic_counts"],
                               rtol=1e-5)


@pytest.mark.xdist_group("minigrid_batch")
def test_bonus_has_no_gradient_into_its_models(minigrid_batch):
    env, params, traj = minigrid_batch
    m, st = _module("ride", env, params, traj["raw_obs"])
    tr = {**traj, "intrinsic": {"ride": {"episodic_count": jnp.ones((3, 1))}}}
    g = jax.jit(jax.grad(lambda p: m.reward({**st, "params": p}, tr).sum()))(st["params"])
    assert all(float(jnp.abs(x).max()) == 0.0 for x in jax.tree_util.tree_leaves(g))
    # while the models' own loss does train the embedding
    hp = batch_hparams(config_for("ppo"), 1)
    hp1 = jax.tree_util.tree_map(lambda x: x[0], hp)
    g = jax.jit(jax.grad(lambda p: m.losses(p, st, tr, hp1)[0]))(st["params"])
    assert float(jnp.abs(jax.tree_util.tree_leaves(g["embed"])[0]).max()) > 0


@pytest.mark.xdist_group("minigrid_batch")
def test_fwd_target_grad_scales_only_the_forward_losss_gradient_through_its_target(minigrid_batch):
    """``fwd_target_grad`` 0 stops the forward loss's gradient into the embedding through ``phi(s')``, and only
    that: the loss's value, its gradient into the forward model, and its gradient through ``phi(s)`` stay."""
    env, params, traj = minigrid_batch
    m, st = _module("ride", env, params, traj["raw_obs"])
    tr = {**traj, "intrinsic": {}}
    emb = lambda q, o: X.StateEmbedding().apply(q, o[:, 0])

    def by_hand(p, stop):
        phi, nxt = emb(p["embed"], traj["raw_obs"]), emb(p["embed"], traj["next_obs"])
        pred = X.ForwardModel(phi.shape[-1], 7).apply(p["forward"], phi, traj["action"][:, 0])
        return jnp.linalg.norm(pred - (jax.lax.stop_gradient(nxt) if stop else nxt), axis=-1).sum()

    def ours(p, g):
        hp = types.SimpleNamespace(coefs={"inv_coef": jnp.float32(0.0), "fwd_coef": jnp.float32(1.0),
                                          "fwd_target_grad": jnp.float32(g)})
        return m.losses(p, st, tr, hp)[0]

    grad = jax.jit(jax.value_and_grad(ours), static_argnums=1)
    ref = jax.jit(jax.value_and_grad(by_hand), static_argnums=1)
    for g, stop in ((1.0, False), (0.0, True)):
        (v, dg), (v_ref, dg_ref) = grad(st["params"], g), ref(st["params"], stop)
        np.testing.assert_allclose(float(v), float(v_ref), rtol=1e-5)
        for a, b in zip(jax.tree_util.tree_leaves(dg), jax.tree_util.tree_leaves(dg_ref)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-7)
    # the two settings differ in the embedding's gradient, and only there
    (_, d1), (_, d0) = grad(st["params"], 1.0), grad(st["params"], 0.0)
    diff = jax.tree_util.tree_map(lambda a, b: float(jnp.abs(a - b).max()), d1, d0)
    assert max(jax.tree_util.tree_leaves(diff["embed"])) > 1e-4
    assert max(jax.tree_util.tree_leaves(diff["forward"])) == 0.0


@pytest.mark.xdist_group("minigrid_batch")
def test_the_models_log_a_blind_guess_accuracy_and_the_embeddings_scale(minigrid_batch):
    """``inverse_prior_accuracy`` is the share of the rollout's commonest action (what a blind guess scores)
    and ``embed_norm`` the mean ``||phi(s)||``; neither changes the loss."""
    env, params, traj = minigrid_batch
    m, st = _module("ride", env, params, traj["raw_obs"])
    hp = types.SimpleNamespace(coefs={"inv_coef": jnp.float32(0.1), "fwd_coef": jnp.float32(10.0),
                                      "fwd_target_grad": jnp.float32(1.0)})
    phi = X.StateEmbedding().apply(st["params"]["embed"], traj["raw_obs"][:, 0])
    losses = jax.jit(lambda p, tr: m.losses(p, st, tr, hp))
    for actions, share in (([0, 4, 1], 1 / 3), ([2, 2, 1], 2 / 3)):
        loss, aux = losses(st["params"], {**traj, "action": jnp.array(actions)[:, None], "intrinsic": {}})
        assert float(aux["inverse_prior_accuracy"]) == pytest.approx(share)
        assert float(aux["embed_norm"]) == pytest.approx(float(jnp.linalg.norm(phi, axis=-1).mean()), rel=1e-5)
        assert float(loss) == pytest.approx(float(10 * aux["forward_loss"] + 0.1 * aux["inverse_loss"]), rel=1e-5)


@pytest.mark.xdist_group("minigrid_batch")
def test_bonus_models_start_from_the_original_codes_orthogonal_initialisers(minigrid_batch):
    """As ``src/models.py`` of the RIDE code: orthogonal weights, gain sqrt(2) (ReLU's) for the embedding's
    convolutions and the forward and inverse models' hidden layers, gain 1 for their outputs, zero biases.
    The scale matters: RIDE's reward is the embedding's step size, and flax's default (LeCun normal) starts
    the embedding about half as large."""
    env, params, traj = minigrid_batch
    for kind in ("ride", "rnd"):
        _, st = _module(kind, env, params, traj["raw_obs"])
        p = st["params"]
        layers = [(p["predictor" if kind == "rnd" else "embed"]["params"][f"Conv_{i}"], 2.0) for i in range(3)]
        if kind == "ride":
            for model in ("forward", "inverse"):
                # the hidden layer is the 256-wide one (flax names the output layer Dense_0: built first)
                layers += [(d, 2.0 if d["kernel"].shape[-1] == 256 else 1.0) for d in p[model]["params"].values()]
        for layer, gain_sq in layers:
            w = np.asarray(layer["kernel"]).reshape(-1, layer["kernel"].shape[-1])
            gram = w.T @ w if w.shape[0] >= w.shape[1] else w @ w.T
            np.testing.assert_allclose(gram, gain_sq * np.eye(len(gram)), atol=1e-4)
            assert not np.asarray(layer["bias"]).any()


@pytest.mark.xdist_group("minigrid_batch")
def test_on_step_keys_on_the_final_state_of_finished_episodes(minigrid_batch):
    env, params, _ = minigrid_batch
    m = X.ExplorationBonus("ride", env, params)
    reset = jax.jit(jax.vmap(env.reset_to_level, in_axes=(0, None)))
    _, s0 = reset(jnp.arange(2), params)
    _, s1 = reset(jnp.arange(2, 4), params)
    obs = jnp.zeros((2, 7, 7, 3), jnp.uint8)
    ep = jax.jit(m.init_episodic, static_argnums=0)(2, obs, s0)
    act = jnp.zeros(2, jnp.int32)
    on_step = jax.jit(lambda e, done: m.on_step({}, e, Transition(obs, act, obs, done, obs, s1, s0)))
    ep, feats = on_step(ep, jnp.array([True, False]))
    assert feats["episodic_count"].tolist() == [1.0, 1.0]
    assert ep["visits"]["size"].tolist() == [0, 1]  # the finished episode's table is cleared
    _, feats = on_step(ep, jnp.array([False, False]))
    assert feats["episodic_count"].tolist() == [1.0, 2.0]


# ------------------------------------------------------------------ training
def _tiny(bonus: str, algo: str = "ppo", **kw):
    opts = {"env": "MultiRoom-N2-S4", "num_envs": 4, "num_steps": 24, "total_steps": 4 * 24 * 2, "log_every": 2,
            "torso": "minigrid", "hidden": [16], "bonus": bonus, "int_coef": 0.5, "num_eval_envs": 2,
            "eval_steps": 4, "count_table_bits": 10, "coefs": {"int_lr": 1e-3}, **kw}
    return config_for(algo, opts)


def _chunk(cfg):
    tr = Trainer(cfg)
    hp = batch_hparams(cfg)
    state = tr.init(run_keys(cfg), hp)
    return tr, hp, state


@pytest.mark.parametrize("bonus", ["count", "rnd", "icm", "only_episodic_counts", "no_episodic_counts"])
def test_each_bonus_trains_without_nan(bonus):
    tr, hp, state = _chunk(_tiny(bonus))
    state, metrics, _ = tr.chunk(state, hp, jnp.int32(0))
    r = np.asarray(metrics[f"{bonus}/reward"])
    assert np.all(np.isfinite(r)) and np.all(r > 0)
    for k, v in metrics.items():
        if k.startswith("loss/") or k.endswith("_loss"):
            assert np.all(np.isfinite(np.asarray(v))), k


@pytest.fixture(scope="module")
def ride_impala():
    """RIDE on the thesis's learner (V-trace, PG, RMSProp, reward clip, stacked LSTM), tiny."""
    cfg = _tiny("ride", "impala", cell="lstm", rnn_size=16, rnn_layers=2, reward_clip=1.0, lr_schedule="linear",
                num_minibatches=1, num_epochs=1)
    return _chunk(cfg)


def test_ride_on_the_impala_learner_trains_its_models_only_by_their_loss(ride_impala):
    tr, hp, state = ride_impala
    s1, metrics, _ = tr.chunk(state, hp, jnp.int32(0))
    assert np.all(np.isfinite(np.asarray(metrics["ride/forward_loss"])))
    assert np.all(np.isfinite(np.asarray(metrics["loss/policy"])))
    changed = lambda a, b: any(bool(jnp.any(x != y)) for x, y in
                               zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))
    assert changed(state.params, s1.params)
    assert changed(state.intr["ride"]["params"], s1.intr["ride"]["params"])
    # with the models' own learning rate at 0 the RL update leaves them exactly as they were
    hp0 = hp.replace(coefs={**hp.coefs, "int_lr": jnp.zeros_like(hp.coefs["int_lr"])})
    s0, _, _ = tr.chunk(state, hp0, jnp.int32(0))
    assert changed(state.params, s0.params)
    assert not changed(state.intr["ride"]["params"], s0.intr["ride"]["params"])


def test_ride_at_int_coef_zero_learns_exactly_as_no_bonus(ride_impala):
    """The control that shares RIDE's program (``--sweep int_coef=0.1,0``) is the no-bonus run: same keys, same
    policy updates, with RIDE's models trained beside it and their reward multiplied by 0."""
    tr, hp, state = ride_impala
    s_ride, _, _ = tr.chunk(state, hp.replace(int_coef=jnp.zeros_like(hp.int_coef)), jnp.int32(0))
    tr_none, hp_none, state_none = _chunk(tr.cfg.replace(bonus="none"))
    s_none, _, _ = tr_none.chunk(state_none, hp_none, jnp.int32(0))
    leaves = jax.tree_util.tree_leaves
    assert len(leaves(state.params)) == len(leaves(state_none.params))
    for a, b in zip(leaves(state.params), leaves(state_none.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for a, b in zip(leaves(s_ride.params), leaves(s_none.params)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
    assert any(bool(jnp.any(a != b)) for a, b in zip(leaves(state.params), leaves(s_ride.params)))


def test_ablations_change_exactly_what_they_name():
    base = config_for("impala", X.METHODS["no_episodic_counts"]).to_dict()
    ablated = config_for("impala", X.METHODS["no_entropy_no_episodic_counts"]).to_dict()
    assert {k for k in base if base[k] != ablated[k]} == {"ent_coef"} and ablated["ent_coef"] == 0.0
    ride = config_for("impala", X.METHODS["ride"]).to_dict()
    for name in ("only_episodic_counts", "no_episodic_counts", "count", "rnd", "icm", "impala"):
        other = config_for("impala", X.METHODS[name]).to_dict()
        assert {k for k in ride if ride[k] != other[k]} == {"bonus"}


def test_unknown_bonus_is_rejected_before_compiling():
    from jaxrl_gen.algos.registry import validate
    from jaxrl_gen.config import ConfigError

    with pytest.raises(ConfigError, match="ride"):
        validate(_tiny("curiosity"))


def _multi(bonus: str, runs: list[dict]):
    """One program of ``bonus`` (several joined by '+'), its runs on the same key with the given traced values."""
    cfg = _tiny(bonus, coefs={"int_lr": 1e-3, "bonus_pick": 0.0, "int_coef_icm": 1.0} if "icm" in bonus else
                {"int_lr": 1e-3, "bonus_pick": 0.0})
    tr, n = Trainer(cfg), len(runs)
    hp = batch_hparams(cfg, n)
    col = lambda k, d: jnp.array([r.get(k, d) for r in runs], jnp.float32)
    coefs = {**hp.coefs, "bonus_pick": col("pick", 0.0)}
    if "int_coef_icm" in hp.coefs:
        coefs["int_coef_icm"] = col("int_coef_icm", 1.0)
    hp = hp.replace(int_coef=col("int_coef", 0.5), coefs=coefs)
    state = tr.init(jnp.repeat(run_keys(cfg, 1), n, axis=0), hp)
    s, metrics, _ = tr.chunk(state, hp, jnp.int32(0))
    return s, metrics


def test_several_bonuses_in_one_program_each_run_learns_from_its_pick():
    """``bonus = "ride+icm"``: run i learns from bonus ``coefs.bonus_pick`` only, scaled by int_coef x
    ``coefs.int_coef_NAME``; the other module's reward never reaches its policy."""
    runs = [{"pick": 0}, {"pick": 1}, {"pick": 1, "int_coef": 0.25, "int_coef_icm": 2.0}, {"pick": 0, "int_coef_icm": 7.0}]
    s, m = _multi("ride+icm", runs)
    s_rnd, m_rnd = _multi("ride+rnd", [{"pick": 0}])
    leaves = jax.tree_util.tree_leaves
    run = lambda tree, i: [np.asarray(x[i]) for x in leaves(tree)]
    same = lambda a, b: all(np.allclose(x, y, rtol=1e-5, atol=1e-6) for x, y in zip(a, b))
    # picking RIDE: the same policy whatever sits beside it (ICM here, RND there) and whatever ICM's scale
    assert same(run(s.params, 0), run(s_rnd.params, 0)) and same(run(s.params, 0), run(s.params, 3))
    np.testing.assert_allclose(np.asarray(m["ride/reward"])[:, 0], np.asarray(m_rnd["ride/reward"])[:, 0], rtol=1e-5)
    # picking ICM: another policy; int_coef 0.25 x int_coef_icm 2 learns as 0.5 x 1
    assert not same(run(s.params, 0), run(s.params, 1))
    assert same(run(s.params, 1), run(s.params, 2))
    # both modules train their models in every run
    for name in ("ride", "icm"):
        assert np.all(np.isfinite(np.asarray(m[f"{name}/forward_loss"])))


@pytest.mark.parametrize("bonus, coefs, match", [
    ("ride+ride", {}, "distinct"), ("none+ride", {}, "joined by"), ("ride+curiosity", {}, "rnd"),
    ("ride+icm", {"bonus_pick": 2.0}, "0 = ride, 1 = icm"), ("ride", {"bonus_pick": 0.5}, "0 = ride"),
    ("ride+icm", {"int_coef_curiosity": 1.0}, "unknown traced coefficient 'int_coef_curiosity'"),
])
def test_bad_bonus_lists_and_picks_are_rejected_before_compiling(bonus, coefs, match):
    from jaxrl_gen.algos.registry import validate
    from jaxrl_gen.config import ConfigError

    with pytest.raises(ConfigError, match=match):
        validate(_tiny(bonus, coefs=coefs))
