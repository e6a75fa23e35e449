"""Config files: ``base = "..."`` includes, merge order, and the errors for bad files."""
from pathlib import Path

import pytest

from jaxrl_gen.config import ConfigError, load_file
from jaxrl_gen.run import resolve


def _write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def test_base_overrides_and_merges_tables(tmp_path: Path):
    _write(tmp_path, "a.toml", 'env = "GridNav-5x5"\nlr = 0.001\nnum_envs = 8\ncoefs = { fwd_coef = 10.0, inv_coef = 0.1 }\n')
    _write(tmp_path, "sub/b.toml", 'base = "../a.toml"\nlr = 0.002\ncoefs = { inv_coef = 0.5 }\n')
    c = _write(tmp_path, "c.yaml", "base: sub/b.toml\nnum_envs: 4\n")
    assert load_file(c) == {"env": "GridNav-5x5", "lr": 0.002, "num_envs": 4,
                            "coefs": {"fwd_coef": 10.0, "inv_coef": 0.5}}
    cfg, _ = resolve(["--config", str(c), "--lr", "0.003"])
    assert (cfg.env, cfg.lr, cfg.num_envs, cfg.coefs["inv_coef"], cfg.coefs["fwd_coef"]) == ("GridNav-5x5", 0.003, 4, 0.5, 10.0)


def test_base_cycle_and_bad_base_are_errors(tmp_path: Path):
    a = _write(tmp_path, "a.toml", 'base = "b.toml"\n')
    _write(tmp_path, "b.toml", 'base = "a.toml"\n')
    with pytest.raises(ConfigError, match="include each other"):
        load_file(a)
    with pytest.raises(ConfigError, match="not found"):
        load_file(_write(tmp_path, "c.toml", 'base = "missing.toml"\n'))
    with pytest.raises(ConfigError, match="'base' must be"):
        load_file(_write(tmp_path, "d.toml", "base = 3\n"))
    with pytest.raises(ConfigError, match="'base' must be"):
        load_file(_write(tmp_path, "d2.toml", "base = []\n"))
    with pytest.raises(ConfigError, match="e.toml"):
        load_file(_write(tmp_path, "e.toml", "lr = = 1\n"))


def test_list_of_bases_merges_left_to_right(tmp_path: Path):
    _write(tmp_path, "common.toml", "gamma = 0.9\nlr = 0.1\n")
    _write(tmp_path, "task.toml", 'base = "common.toml"\nenv = "MultiRoom-N4-S5"\nlr = 0.2\ncoefs = { inv_coef = 0.5 }\n')
    _write(tmp_path, "learner.toml", 'base = "common.toml"\nnum_envs = 8\ncoefs = { fwd_coef = 2.0 }\n')
    both = _write(tmp_path, "both.toml", 'base = ["task.toml", "learner.toml"]\nnum_steps = 4\n')
    # learner.toml comes last, so its chain's lr (0.1, from common.toml) wins over task.toml's 0.2;
    # including common.toml twice (a diamond) is not a cycle
    assert load_file(both) == {
        "gamma": 0.9, "lr": 0.1, "env": "MultiRoom-N4-S5", "num_envs": 8, "num_steps": 4,
        "coefs": {"inv_coef": 0.5, "fwd_coef": 2.0},
    }
    loop = _write(tmp_path, "loop.toml", 'base = ["task.toml", "loop.toml"]\n')
    with pytest.raises(ConfigError, match="include each other"):
        load_file(loop)


def test_candidate_preset_is_its_base_plus_its_changes():
    root = Path(__file__).parent.parent / "experiments" / "ride"
    base, cand = load_file(root / "ppo-MultiRoom-N12-S10.toml"), load_file(root / "ppo-MultiRoom-N12-S10-totalnorm.toml")
    changed = {k for k in cand if cand[k] != base.get(k)}
    assert changed == {"int_coef", "ext_coef", "bonus_norm", "separate_value", "value_epochs", "value_clip", "max_grad_norm"}


def test_a_run_trains_whole_chunks_and_says_so(capsys, monkeypatch):
    """``total_steps`` is trained as whole chunks of ``log_every`` updates (each chunk is one compiled
    program), and the start line gives the steps the run will take when they differ from it."""
    from jaxrl_gen import run
    from jaxrl_gen.config import Config

    small = Config(num_envs=32, num_steps=32, total_steps=8192, log_every=20)
    assert (small.num_updates, small.updates_run) == (8, 20)
    thesis = Config(num_envs=32, num_steps=100, total_steps=100_000_000, log_every=100)
    assert (thesis.num_updates, thesis.updates_run) == (31_250, 31_300)
    assert Config(num_envs=32, num_steps=32, total_steps=20 * 1024, log_every=20).updates_run == 20

    class Started(Exception):
        pass

    def started(*args, **kwargs):
        raise Started

    monkeypatch.setattr("jaxrl_gen.launch.train_run", started)
    cfg, args = resolve(["--num-envs", "32", "--num-steps", "32", "--total-steps", "8192"])
    with pytest.raises(Started):
        run._train(cfg, args, False)
    err = capsys.readouterr().err
    assert "20 updates, 20,480 env steps per seed (total_steps 8,192 as whole chunks of log_every=20 updates" in err
