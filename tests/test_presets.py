"""Every config file shipped in experiments/ parses and validates (no compile), and its values reach
the config unchanged: a preset with a misspelt key or a bad choice fails here rather than after a GPU
lease has started."""
from pathlib import Path

import pytest

from jaxrl_gen.config import load_file
from jaxrl_gen.run import resolve

PRESETS = sorted((Path(__file__).parent.parent / "experiments").rglob("*.toml"))


def test_presets_found():
    assert len(PRESETS) >= 10


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.name)
def test_preset_validates(path: Path):
    cfg, _ = resolve(["--config", str(path)])
    opts = load_file(path)
    opts.pop("sweep", None)
    for key, value in opts.items():
        got = getattr(cfg, key)
        if isinstance(value, dict):
            assert {k: got[k] for k in value} == pytest.approx(value), key
        elif isinstance(value, list):
            assert list(got) == value, key
        else:
            assert got == value, key
