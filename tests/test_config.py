"""Parameters: defaults, TOML overrides, --set overrides, and clear errors."""

import pytest

from fuzzyseg_cli.config import Config, load_config
from fuzzyseg_cli.errors import FuzzysegError


def test_defaults_have_every_section():
    cfg = Config()
    assert set(cfg.to_dict()) == {"sim", "laser", "sonar", "fusion", "grid"}
    assert cfg.grid.cell_size == pytest.approx(0.10)
    assert all(isinstance(v, str) for v in cfg.flat().values())


def test_toml_then_set_overrides(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[grid]\ncell_size = 0.2\n[sim]\nseed = 7\n")
    cfg = load_config(path, ["grid.cell_size=0.05"])
    assert cfg.grid.cell_size == pytest.approx(0.05)
    assert cfg.sim.seed == 7
    assert Config().grid.cell_size == pytest.approx(0.10)  # defaults untouched


@pytest.mark.parametrize("sets, words", [
    (["grid.nope=1"], "unknown parameter grid.nope"),
    (["nosuch.x=1"], "unknown parameter section"),
    (["grid.cell_size=abc"], "grid.cell_size"),
    (["grid"], "section.name=value"),
])
def test_bad_overrides_name_the_problem(sets, words):
    with pytest.raises(FuzzysegError, match=words):
        load_config(None, sets)


def test_bad_toml_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[grid\n")
    with pytest.raises(FuzzysegError, match="not valid TOML"):
        load_config(path)
    with pytest.raises(FuzzysegError, match="no such config file"):
        load_config(tmp_path / "missing.toml")
