"""Parameters: defaults, TOML overrides, --set overrides, and clear errors."""

import pytest

from fuzzyseg_cli.config import Config, apply_overrides
from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.io.configfile import load_config


def test_every_flat_parameter_round_trips_through_set():
    # `fuzzyseg params` prints flat() values; feeding them back with --set gives the config
    cfg = Config()
    assert set(cfg.to_dict()) == {"sim", "laser", "sonar", "fusion", "grid"}
    back = load_config(None, [f"{k}={v}" for k, v in cfg.flat().items()])
    assert back == cfg


def test_toml_then_set_overrides(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[grid]\ncell_size = 0.2\n[sim]\nseed = 7\n")
    cfg = load_config(path, ["grid.cell_size=0.05"])
    assert cfg.grid.cell_size == pytest.approx(0.05)
    assert cfg.sim.seed == 7
    base = Config()
    apply_overrides(base, {"grid": {"cell_size": "0.3"}})
    assert base == Config()  # overrides make a new config; the one given is untouched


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
    with pytest.raises(FuzzysegError, match=r"no such file \(the config file\)"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(FuzzysegError, match="cannot read config file"):
        load_config(tmp_path)  # a folder, not a file


def test_every_default_is_within_its_range():
    apply_overrides(Config(), Config().to_dict())


@pytest.mark.parametrize("key, value, words", [
    ("grid.obs_floor", 1.5, "must be >= 0 and <= 1"),
    ("grid.cell_size", float("inf"), "not a finite number"),
    ("laser.n_min", 1, "must be >= 2"),
    ("sim.duration", 0, "must be > 0")])
def test_out_of_range_parameters_name_the_range(key, value, words):
    section, name = key.split(".")
    with pytest.raises(FuzzysegError, match=words.replace("(", r"\(")):
        apply_overrides(Config(), {section: {name: value}})
