"""The shared actor-critic core: compile-once, determinism, learning, and each extension point."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from conftest import tiny

from jaxrl_gen.algos.core import Algorithm, Trainer, batch_hparams, run_keys
from jaxrl_gen.algos.plugins import OBS_TRANSFORMS, IntrinsicReward, LossTerm
from jaxrl_gen.config import ConfigError, HParams

leaves = jax.tree_util.tree_leaves


def _train(trainer, cfg, hp=None, n=None):
    hp = batch_hparams(cfg, n) if hp is None else hp
    return trainer.train(run_keys(cfg, n), hp)


def _same(a, b):
    return all(np.array_equal(x, y, equal_nan=True) for x, y in zip(leaves(a), leaves(b)))


def test_train_is_one_program_for_seeds_and_traced_hparams():
    cfg = tiny(num_seeds=4)
    trainer = Trainer(cfg)
    chex.clear_trace_counter()
    train = jax.jit(chex.assert_max_traces(trainer._train, n=1))
    hp = batch_hparams(cfg)
    s1, m1, _ = train(run_keys(cfg), hp)
    # other learning rates and entropy coefficients per run: same program, no retrace
    hp2 = hp.replace(lr=jnp.array([1e-4, 1e-3, 3e-3, 1e-2]), ent_coef=jnp.array([0.0, 0.01, 0.02, 0.05]))
    s2, m2, _ = train(run_keys(cfg), hp2)
    assert m1["loss/policy"].shape == (cfg.num_chunks, cfg.log_every, 4)
    # runs differ from each other (different seeds) and respond to their own hyperparameters
    p = leaves(s1.params)[0]
    assert not np.allclose(p[0], p[1])
    assert not np.allclose(leaves(s2.params)[0][3], p[3])


def test_same_seed_same_numbers():
    cfg = tiny()
    a = _train(Trainer(cfg), cfg)
    b = _train(Trainer(cfg), cfg)
    assert _same(a[1], b[1]) and _same(a[0].params, b[0].params)


def test_vmapped_seed_equals_single_run():
    cfg = tiny(num_seeds=2)
    trainer = Trainer(cfg)
    _, m, _ = _train(trainer, cfg)
    cfg1 = tiny(num_seeds=1, seed=1)
    _, m1, _ = _train(Trainer(cfg1), cfg1)
    np.testing.assert_allclose(m["loss/value"][..., 1], m1["loss/value"][..., 0], rtol=1e-5, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("algo, opts", [
    ("ppo", dict(total_steps=40_000, num_epochs=4, num_minibatches=4, log_every=10)),
    # the V-trace learner (one gradient step per rollout, at its registry defaults) learns too, on 1.5x the frames
    ("impala", dict(total_steps=60_000, log_every=20)),
])
def test_learns_gridnav_well_above_random(algo, opts):
    cfg = tiny(algo, num_envs=16, num_steps=32, hidden=[64, 64], num_levels=0, num_eval_envs=64, eval_steps=20,
               **opts)
    trainer = Trainer(cfg)
    state0 = trainer.init(run_keys(cfg), batch_hparams(cfg))
    random_ret = float(jax.vmap(trainer._evaluate_all)(state0)["eval_train/return"][0])
    _, metrics, evals = _train(trainer, cfg)
    final = float(evals["eval_train/return"][-1, 0])
    assert final > random_ret + 0.3, (random_ret, final)


def test_continuous_actions_gaussian_head():
    cfg = tiny(env="pointmass")
    state, m, _ = _train(Trainer(cfg), cfg)
    assert np.isfinite(m["loss/policy"]).all() and np.isfinite(m["loss/entropy"]).all()
    assert "log_std" in str(jax.tree_util.tree_structure(state.params))


@pytest.mark.parametrize("opts", [dict(obs_norm=True, reward_norm=True, lr_schedule="linear"),
                                  dict(algo="impala"), dict(algo="ppo-lstm"), dict(cell="gru", algo="impala"),
                                  dict(reset_ratio=2), dict(level_pool=8)])
def test_variants_train_without_nan(opts):
    cfg = tiny(**opts)
    state, m, ev = _train(Trainer(cfg), cfg)
    for k in ("loss/policy", "loss/value", "loss/entropy"):
        assert np.isfinite(m[k]).all(), k
    assert all(np.isfinite(x).all() for x in leaves(state.params))


# ---------------------------------------------------------------- (a) extra loss terms
class ValueProbe(LossTerm):
    """Own linear probe fitting the value target from detached features (own_term), plus an agent
    term penalising feature norms (agent_term)."""

    name = "probe"
    coefs = ("probe_coef", "own_scale")

    def init(self, key, net, obs):
        return {"w": jnp.zeros(16), "b": jnp.zeros(())}

    def optimizer(self, hp):
        return optax.sgd(0.1)

    def loss(self, ctx, own):
        pred = ctx.out.features @ own["w"] + own["b"]
        own_term = ctx.hp.coefs["own_scale"] * ((pred - ctx.batch["ret"]) ** 2).mean()
        agent_term = ctx.hp.coefs["probe_coef"] * (ctx.out.features**2).mean()
        return agent_term, own_term, {"fit": own_term}


def test_loss_term_trains_own_params_and_reaches_agent_only_through_agent_term():
    cfg = tiny(coefs={"probe_coef": 1.0, "own_scale": 1.0})
    trainer = Trainer(cfg, Algorithm("probe", loss_terms=(ValueProbe(),)))
    hp = batch_hparams(cfg)
    run = lambda **c: _train(trainer, cfg, hp.replace(coefs={**hp.coefs, **{k: jnp.full(1, v, jnp.float32) for k, v in c.items()}}))
    s1, m1, _ = run()
    own = s1.terms["probe"][0]
    assert float(jnp.abs(own["w"]).sum()) > 0, "own params must be trained by own optimiser"
    assert "probe/fit" in m1
    s_big_own, _, _ = run(own_scale=1000.0)
    assert _same(s1.params, s_big_own.params), "own_term must not reach the agent"
    assert not _same(s1.terms, s_big_own.terms)
    s_no_agent, _, _ = run(probe_coef=0.0)
    assert not _same(s1.params, s_no_agent.params), "agent_term must reach the agent"


def test_coefs_names_are_the_librarys_or_a_plugins_declared_ones():
    """A typo in ``coefs`` is refused (it would leave the default in force, silently), naming the close ones;
    a plug-in's declared names are accepted only in a program that has the plug-in."""
    from jaxrl_gen.algos.registry import validate

    for bad, hint in (({"fwd_coeff": 1.0}, "Did you mean 'fwd_coef'"), ({"probe_coef": 1.0}, "declares the names")):
        with pytest.raises(ConfigError, match=hint):
            validate(tiny(coefs=bad))
    validate(tiny(coefs={"fwd_coef": 1.0, "int_coef_count": 2.0}))  # known whatever the bonus
    cfg = tiny(coefs={"probe_coef": 1.0, "own_scale": 1.0})
    validate(cfg, Algorithm("probe", loss_terms=(ValueProbe(),)))

    class Undeclared(ValueProbe):
        coefs = ("probe_coef",)

    with pytest.raises(ConfigError, match="own_scale"):
        Trainer(cfg, Algorithm("probe", loss_terms=(Undeclared(),)))


# ---------------------------------------------------------------- (b) intrinsic rewards
class EpisodeStepBonus(IntrinsicReward):
    """Episodic state: steps since the episode began (reset on done). Bonus 1/sqrt(n); own
    'training step' tracks the mean extrinsic reward."""

    name = "stepbonus"

    def init(self, key, obs, num_actions):
        return {"mean_ext": jnp.zeros(()), "updates": jnp.zeros((), jnp.int32)}

    def init_episodic(self, num_envs, obs, env_state):
        return jnp.zeros(num_envs, jnp.int32)

    def on_step(self, state, episodic, tr):
        n = episodic + 1
        return jnp.where(tr.done, 0, n), {"n": n, "time": tr.env_state.env_state.time}

    def reward(self, state, traj):
        return 1.0 / jnp.sqrt(traj["intrinsic"][self.name]["n"].astype(jnp.float32))

    def update(self, state, traj, hp, key):
        return {"mean_ext": traj["ext_reward"].mean(), "updates": state["updates"] + 1}, {"seen": traj["ext_reward"].mean()}


def test_intrinsic_module_episodic_state_reward_and_own_update():
    cfg = tiny(int_coef=0.5, env_options={"max_steps": 5})
    trainer = Trainer(cfg, Algorithm("bonus", intrinsic=(EpisodeStepBonus(),)))
    state = trainer.init(run_keys(cfg), batch_hparams(cfg))
    single = jax.tree_util.tree_map(lambda x: x[0], state)
    _, traj = jax.jit(trainer._rollout)(single, jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg)))
    feats = traj["intrinsic"]["stepbonus"]
    # the episodic counter restarts with each episode: it equals the env's in-episode step count,
    # except on the step where the env reset (time 0 after the reset)
    done = np.asarray(traj["done"])
    n, t = np.asarray(feats["n"]), np.asarray(feats["time"])
    np.testing.assert_array_equal(n[~done], t[~done])
    assert (t[done] == 0).all() and done.any()
    s, m, _ = _train(trainer, cfg)
    assert int(s.intr["stepbonus"]["updates"][0]) == trainer.num_updates
    assert np.all(m["stepbonus/reward"] > 0)
    s0, _, _ = _train(trainer, cfg, batch_hparams(cfg.replace(int_coef=0.0)))
    assert not _same(s.params, s0.params), "the bonus must change learning"


def test_a_custom_intrinsic_modules_own_scale_is_accepted_and_read():
    """``coefs.int_coef_NAME`` of a custom intrinsic module is the scale the core reads for it
    (``Trainer._bonus_pick``): validation accepts it in a program that has the module, and refuses it elsewhere."""
    from jaxrl_gen.algos.registry import validate

    cfg = tiny(coefs={"int_coef_stepbonus": 2.5})
    algo = Algorithm("bonus", intrinsic=(EpisodeStepBonus(),))
    validate(cfg, algo)
    with pytest.raises(ConfigError, match="int_coef_stepbonus"):
        validate(cfg)
    _, scale = Trainer(cfg, algo)._bonus_pick(HParams.from_config(cfg))
    assert float(scale) == 2.5


class ScaledStepBonus(EpisodeStepBonus):
    """The same bonus times 7: a bonus whose raw scale differs and nothing else."""

    def reward(self, state, traj):
        return 7.0 * super().reward(state, traj)


def _train_with(bonus, **kw):
    cfg = tiny(env_options={"max_steps": 5}, **kw)
    return _train(Trainer(cfg, Algorithm("bonus", intrinsic=(bonus,))), cfg)


def test_bonus_norm_intrinsic_removes_the_bonus_scale():
    s1, m1, _ = _train_with(EpisodeStepBonus(), int_coef=0.5, bonus_norm="intrinsic")
    s7, m7, _ = _train_with(ScaledStepBonus(), int_coef=0.5, bonus_norm="intrinsic")
    np.testing.assert_allclose(m7["bonus_norm/return_std"], 7 * m1["bonus_norm/return_std"], rtol=1e-4)
    for a, b in zip(leaves(s1.params), leaves(s7.params)):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-5)
    r1, _, _ = _train_with(EpisodeStepBonus(), int_coef=0.5)
    r7, _, _ = _train_with(ScaledStepBonus(), int_coef=0.5)
    assert not np.allclose(leaves(r1.params)[0], leaves(r7.params)[0], atol=1e-4), "raw bonuses must differ"


def test_bonus_norm_total_sees_only_the_coefficient_ratio():
    s1, m1, _ = _train_with(EpisodeStepBonus(), ext_coef=1.0, int_coef=0.1, bonus_norm="total")
    s5, m5, _ = _train_with(EpisodeStepBonus(), ext_coef=5.0, int_coef=0.5, bonus_norm="total")
    np.testing.assert_allclose(m5["bonus_norm/return_std"], 5 * m1["bonus_norm/return_std"], rtol=1e-4)
    for a, b in zip(leaves(s1.params), leaves(s5.params)):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-5)


def test_return_normalize_matches_a_numpy_discounted_return():
    cfg = tiny()
    state = jax.tree_util.tree_map(lambda x: x[0], Trainer(cfg).init(run_keys(cfg), batch_hparams(cfg)))
    rng = np.random.default_rng(0)
    r = rng.random((6, cfg.num_envs)).astype(np.float32)
    done = rng.random((6, cfg.num_envs)) < 0.3
    for d in (done, None):
        out, s = Trainer._return_normalize(state, jnp.asarray(r), None if d is None else jnp.asarray(d), 0.9)
        acc, rets = np.zeros(cfg.num_envs), []
        for t in range(6):
            acc = 0.9 * acc + r[t]
            rets.append(acc)
            if d is not None:
                acc = np.where(d[t], 0.0, acc)
        rets = np.stack(rets)
        np.testing.assert_allclose(s.mix_acc, acc, rtol=1e-5)
        np.testing.assert_allclose(out, r / rets.std(), rtol=1e-3)


def test_bonus_norm_bad_combinations_are_rejected():
    from jaxrl_gen.algos.registry import validate

    with pytest.raises(ConfigError, match="reward_norm=false"):
        validate(tiny(bonus_norm="total", reward_norm=True))
    with pytest.raises(ConfigError, match="needs an intrinsic reward.*ride"):
        Trainer(tiny(bonus_norm="intrinsic"))
    with pytest.raises(ConfigError, match="none, intrinsic, total"):
        validate(tiny(bonus_norm="rnd"))


# ---------------------------------------------------------------- (c) observation transforms
def test_obs_transform_applies_inside_loss_only():
    calls = []

    def shuffle(key, obs):
        calls.append(obs.shape)
        return obs[::-1]

    OBS_TRANSFORMS["test_reverse"] = shuffle
    try:
        cfg = tiny(obs_transform="test_reverse")
        s1, m1, _ = _train(Trainer(cfg), cfg)
    finally:
        del OBS_TRANSFORMS["test_reverse"]
    cfg0 = tiny()
    s0, m0, _ = _train(Trainer(cfg0), cfg0)
    assert calls and all(len(c) == 2 for c in calls)  # traced on [minibatch, obs_dim]
    # the first rollout is identical (transform not used when acting), learning differs
    np.testing.assert_array_equal(m1["train/reward"][0, 0], m0["train/reward"][0, 0])
    assert not _same(s1.params, s0.params)


# ---------------------------------------------------------------- (d) separate nets, own schedule
def test_separate_value_net_updates_on_its_own_schedule():
    cfg = tiny(separate_value=True, value_every=2, value_epochs=3)
    trainer = Trainer(cfg)
    assert [p.kind for p in trainer.phases] == ["policy", "value"]
    hp1 = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
    step = jax.jit(trainer.update_step)
    s_odd, m_odd = step(s, hp1, jnp.int32(1))
    assert _same(s.params["value"], s_odd.params["value"]) and not _same(s.params["policy"], s_odd.params["policy"])
    assert np.isnan(m_odd["loss/value"])
    s_even, m_even = step(s, hp1, jnp.int32(2))
    assert not _same(s.params["value"], s_even.params["value"]) and np.isfinite(m_even["loss/value"])
    assert set(s.opt_state) == {"policy", "value"}


def test_target_kl_skips_the_minibatches_after_the_kl_passes_it():
    """target_kl 0 (off) and a huge one give the same update; a tiny one applies only the first
    minibatch (its KL to the rollout policy is 0) and skips the other 3 of 2 epochs x 2 minibatches.
    ``loss/approx_kl_max`` is the largest pre-step KL of the update."""
    cfg = tiny(num_seeds=1)
    trainer = Trainer(cfg)
    hp = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
    step = jax.jit(trainer.update_step)
    s_off, m_off = step(s, hp, jnp.int32(0))
    s_big, m_big = step(s, hp.replace(target_kl=jnp.float32(1e9)), jnp.int32(0))
    s_one, m_one = step(s, hp.replace(target_kl=jnp.float32(1e-12)), jnp.int32(0))
    assert _same(s_off.params, s_big.params) and float(m_off["loss/kl_stopped"]) == 0.0 == float(m_big["loss/kl_stopped"])
    assert float(m_one["loss/kl_stopped"]) == 0.75
    assert not _same(s_one.params, s.params) and not _same(s_one.params, s_off.params)
    assert float(m_one["loss/approx_kl"]) > 0.0
    # the max over minibatch steps is logged beside the mean: the first step's KL is 0, so it is the larger
    assert float(m_off["loss/approx_kl_max"]) > float(m_off["loss/approx_kl"]) > 0.0
    # the rollout's advantage std before normalisation (GAE targets are fixed per phase, so any setting gives it)
    assert float(m_off["loss/adv_std"]) == float(m_one["loss/adv_std"]) > 0.0
    with pytest.raises(ConfigError, match="'target_kl' must be >= 0"):
        Trainer(tiny(target_kl=-0.1))


def test_loss_sum_time_scales_the_gradient_by_the_rollout_length():
    """loss_sum_time: the same losses (logged per sample) with T times the gradient, as the RIDE code's
    sum over time of the mean over envs; so under RMSProp's eps the two updates differ."""
    kw = dict(algo="impala", num_seeds=1, num_epochs=1, num_minibatches=1, max_grad_norm=1e9)
    ups = {}
    for summed in (False, True):
        cfg = tiny(loss_sum_time=summed, **kw)
        trainer = Trainer(cfg)
        hp = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
        s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
        ups[summed] = jax.jit(trainer.update_step)(s, hp, jnp.int32(0))
    (s0, m0), (s1, m1) = ups[False], ups[True]
    assert cfg.num_steps > 1
    np.testing.assert_allclose(m1["grad_norm/joint"] / m0["grad_norm/joint"], cfg.num_steps, rtol=1e-4)
    for k in ("loss/policy", "loss/value", "loss/entropy"):
        np.testing.assert_allclose(m1[k], m0[k], rtol=1e-6)
    assert not _same(s0.params, s1.params)


def test_adv_center_false_scales_the_advantages_without_centring():
    """norm_adv centres and scales; adv_center=false only divides by the std, so signs are kept."""
    from jaxrl_gen.algos.registry import validate

    adv = jnp.array([0.0, 0.0, 0.0, 2.0])
    std = float(np.std([0.0, 0.0, 0.0, 2.0])) + 1e-5
    full = Trainer(tiny())._norm_adv(adv)
    scaled = Trainer(tiny(adv_center=False))._norm_adv(adv)
    np.testing.assert_allclose(full, (np.array([0.0, 0.0, 0.0, 2.0]) - 0.5) / std, rtol=1e-6)
    np.testing.assert_allclose(scaled, np.array([0.0, 0.0, 0.0, 2.0]) / std, rtol=1e-6)
    np.testing.assert_array_equal(Trainer(tiny(norm_adv=False))._norm_adv(adv), adv)
    with pytest.raises(ConfigError, match="set norm_adv=true"):
        validate(tiny(adv_center=False, norm_adv=False))


def test_adv_std_decay_divides_by_the_bias_corrected_moving_std():
    """decay 0 divides by the rollout's own std; decay d by sqrt((d v1 + v2) / (1 + d)) at the second update,
    the bias-corrected moving average of the two rollouts' advantage variances v1, v2."""
    from jaxrl_gen.algos.registry import validate

    cfg = tiny(num_seeds=1)
    trainer = Trainer(cfg)
    hp = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s0 = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
    step = jax.jit(trainer.update_step)
    d = 0.9
    hp_d = hp.replace(adv_std_decay=jnp.float32(d))
    s1, m1 = step(s0, hp, jnp.int32(0))
    assert float(m1["loss/adv_scale"]) == float(m1["loss/adv_std"]) > 0.0
    s1d, m1d = step(s0, hp_d, jnp.int32(0))  # the first average is the first rollout's variance
    np.testing.assert_allclose(float(m1d["loss/adv_scale"]), float(m1d["loss/adv_std"]), rtol=1e-5)
    _, m2d = step(s1d, hp_d, jnp.int32(1))
    v1, v2 = float(m1d["loss/adv_std"]) ** 2, float(m2d["loss/adv_std"]) ** 2
    np.testing.assert_allclose(float(m2d["loss/adv_scale"]), np.sqrt((d * v1 + v2) / (1 + d)), rtol=1e-5)
    with pytest.raises(ConfigError, match=r"must be in \[0, 1\)"):
        validate(tiny(adv_std_decay=1.0))
    with pytest.raises(ConfigError, match="advantage='gae'"):
        validate(tiny(adv_std_decay=0.9, advantage="vtrace"))


# ---------------------------------------------------------------- (e) recurrent carry
def test_recurrent_carry_resets_at_episode_start():
    cfg = tiny(algo="ppo-lstm")
    trainer = Trainer(cfg)
    net = trainer.net
    obs = jnp.ones((2, 50))
    params = net.init(jax.random.PRNGKey(0), obs)
    carry = jax.tree_util.tree_map(lambda c: c + 3.0, net.initial_carry(2))
    _, out_reset = net.apply(params, carry, obs, jnp.array([True, False]))
    _, out_zero = net.apply(params, net.initial_carry(2), obs, jnp.array([False, False]))
    np.testing.assert_allclose(out_reset.value[0], out_zero.value[0], rtol=1e-6)
    assert not np.allclose(out_reset.value[1], out_zero.value[1])


def test_recurrent_minibatches_replay_rollout_sequences():
    # the sequence forward in the loss reproduces the acting-time values exactly
    cfg = tiny(algo="ppo-lstm", env_options={"max_steps": 3})
    trainer = Trainer(cfg)
    hp1 = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
    _, traj = jax.jit(trainer._rollout)(s, hp1)
    out = trainer._forward(s.params, traj, traj["obs"])
    np.testing.assert_allclose(out.value, traj["value"], rtol=1e-5, atol=1e-6)
    assert np.asarray(traj["reset"])[1:].any()


class _DenseBootstrap(Trainer):
    """The reference: the network on every step's final observation."""

    bootstrap_slots = None


@pytest.mark.parametrize("algo", ["ppo", "ppo-lstm"])
def test_parked_truncation_values_equal_a_network_pass_every_step(algo):
    # max_steps 3, T 8: up to ceil(8 / 3) = 3 truncations per env in one rollout, the bound exactly
    cfg = tiny(algo=algo, env_options={"max_steps": 3})
    fast, dense = Trainer(cfg), _DenseBootstrap(cfg)
    assert fast.bootstrap_slots == 3
    hp1 = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], fast.init(run_keys(cfg), batch_hparams(cfg)))
    roll_fast, roll_dense = jax.jit(fast._rollout), jax.jit(dense._rollout)
    s, _ = roll_fast(s, hp1)  # the second rollout starts mid-episode: 3 truncations fit in it
    _, a = roll_fast(s, hp1)
    _, b = roll_dense(s, hp1)
    trunc, term = np.asarray(a["truncated"]), np.asarray(a["terminated"])
    assert trunc.sum(0).max() == 3
    used = ~term  # after a termination the value is never read
    np.testing.assert_allclose(np.asarray(a["next_value"])[used], np.asarray(b["next_value"])[used], rtol=1e-5, atol=1e-6)
    assert np.array_equal(a["action"], b["action"])


@pytest.mark.parametrize("algo", ["ppo", "impala"])
def test_truncation_bootstrap_zero_treats_the_time_limit_as_termination(algo):
    """``truncation_bootstrap = 0`` (the RIDE code's time limit) gives the targets of the same rollout with every
    truncation marked a termination; the default bootstraps them; an update (IMPALA's fused V-trace) reads it."""
    cfg = tiny(algo=algo, env_options={"max_steps": 3})
    tr = Trainer(cfg)
    hps = batch_hparams(cfg)
    hp1 = jax.tree_util.tree_map(lambda x: x[0], hps)
    hp0 = hp1.replace(truncation_bootstrap=jnp.float32(0.0))
    s = jax.tree_util.tree_map(lambda x: x[0], tr.init(run_keys(cfg), hps))
    _, traj = jax.jit(tr._rollout)(s, hp1)
    assert np.asarray(traj["truncated"]).any()
    as_term = {**traj, "terminated": traj["terminated"] | traj["truncated"]}
    cut, ref = tr._targets(s.params, traj, hp0), tr._targets(s.params, as_term, hp1)
    for a, b in zip(cut, ref):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
    assert not np.allclose(cut[0], tr._targets(s.params, traj, hp1)[0])
    s0, _, _ = _train(tr, cfg, hps.replace(truncation_bootstrap=jnp.zeros_like(hps.truncation_bootstrap)))
    s1, _, _ = _train(tr, cfg, hps)
    assert not _same(s0.params, s1.params)


class _SeparateVtrace(Trainer):
    """The reference: V-trace targets from their own forward pass before the loss."""

    fused_vtrace = False


@pytest.mark.parametrize("cell", ["none", "lstm"])
def test_vtrace_from_the_loss_forward_equals_a_separate_targets_pass(cell):
    cfg = tiny(algo="impala", cell=cell, num_epochs=1, num_minibatches=1, env_options={"max_steps": 5})
    fused, ref = Trainer(cfg), _SeparateVtrace(cfg)
    assert fused.fused_vtrace and not Trainer(tiny(algo="impala")).fused_vtrace  # TINY: 2 epochs
    hp1 = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], fused.init(run_keys(cfg), batch_hparams(cfg)))
    a, ma = jax.jit(fused.update_step)(s, hp1, jnp.int32(0))
    b, mb = jax.jit(ref.update_step)(s, hp1, jnp.int32(0))
    for x, y in zip(leaves(a.params), leaves(b.params)):
        np.testing.assert_allclose(x, y, rtol=2e-5, atol=1e-6)
    np.testing.assert_allclose(ma["loss/policy"], mb["loss/policy"], rtol=1e-4, atol=1e-6)
    assert not _same(a.params, s.params)


def test_actor_lag_acts_with_the_params_from_lag_updates_back():
    """actor_lag L: rollout u acts with the learner's params from before update u - L (the initial ones
    before that), so the one-pass IMPALA update, exactly on-policy without a lag (importance ratio 1, KL 0),
    sees its ratio move once the acting params trail the learner's."""
    lag, n_up = 2, 5
    kl = {}
    for L in (0, lag):
        cfg = tiny(algo="impala", num_seeds=1, num_epochs=1, num_minibatches=1, actor_lag=L)
        trainer = Trainer(cfg)
        hp = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
        s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
        assert (s.actor_params is None) == (L == 0)
        step, history, kl[L] = jax.jit(trainer.update_step), [], []
        for u in range(n_up):
            history.append(s.params)
            acting, _ = trainer._acting_params(s)
            assert _same(acting, history[max(u - L, 0)])
            s, m = step(s, hp, jnp.int32(u))
            kl[L].append(float(m["loss/approx_kl"]))
    np.testing.assert_allclose(kl[0], 0.0, atol=1e-6)
    assert abs(kl[lag][0]) < 1e-6  # update 0 learns from the initial params' own rollout
    assert min(kl[lag][1:]) > 1e-6


def test_actor_lag_spread_gives_each_block_of_envs_the_params_of_its_own_age():
    """actor_lag_spread with L blocks: at update u block j - 1 of the envs acts with the params from before
    update u - j, and its network step is that of those params alone on its envs."""
    lag, n_up = 2, 4
    cfg = tiny(algo="impala", num_seeds=1, num_epochs=1, num_minibatches=1, actor_lag=lag, actor_lag_spread=True)
    trainer = Trainer(cfg)
    hp = jax.tree_util.tree_map(lambda x: x[0], batch_hparams(cfg))
    s = jax.tree_util.tree_map(lambda x: x[0], trainer.init(run_keys(cfg), batch_hparams(cfg)))
    step, history = jax.jit(trainer.update_step), []
    for u in range(n_up):
        history.append(s.params)
        acting, _ = trainer._acting_params(s)
        for j in range(1, lag + 1):
            assert _same(jax.tree_util.tree_map(lambda x: x[j - 1], acting), history[max(u - j, 0)])
        s, _ = step(s, hp, jnp.int32(u))
    block = cfg.num_envs // lag
    assert not _same(*(jax.tree_util.tree_map(lambda x, j=j: x[j], acting) for j in range(lag)))  # blocks differ
    obs = s.obs.astype(jnp.float32)
    carry, out = trainer._act(acting, s.carry, obs, s.reset)
    for j in range(lag):
        p = jax.tree_util.tree_map(lambda x: x[j], acting)
        carry_j, out_j = trainer.net.apply(p, s.carry, obs, s.reset)
        rows = slice(j * block, (j + 1) * block)
        for a, b in zip(jax.tree_util.tree_leaves((carry, out)), jax.tree_util.tree_leaves((carry_j, out_j))):
            np.testing.assert_allclose(a[rows], b[rows], rtol=1e-5, atol=1e-6)
    # a rollout left to pick its acting params acts with update_step's stack, not the learner's own params
    acting, s_ring = trainer._acting_params(s)
    roll = jax.jit(trainer._rollout)
    (s_a, a), (s_b, b) = roll(s, hp), roll(s_ring, hp, acting)
    assert _same(s_a, s_b) and _same(a, b)


def test_actor_lag_must_be_non_negative():
    with pytest.raises(ConfigError, match="actor_lag"):
        Trainer(tiny(actor_lag=-1))


@pytest.mark.parametrize("lag", [0, 3])
def test_actor_lag_spread_needs_a_lag_that_divides_the_envs(lag):
    with pytest.raises(ConfigError, match="actor_lag_spread.*num_envs"):
        Trainer(tiny(actor_lag=lag, actor_lag_spread=True, num_envs=4))
