"""The shipped worlds."""

import numpy as np
import pytest

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.io.linemap import save_line_map
from fuzzyseg_cli.sim.worlds import WORLDS, load_world


@pytest.mark.parametrize("name,size", [("office", (12.5, 9.1)), ("corridor", (15.3, 42.6)),
                                       ("lab", (20.0, 14.0))])
def test_world_sizes_and_materials(name, size):
    world = load_world(name)
    x0, y0, x1, y1 = world.bounds()
    assert (x1 - x0, y1 - y0) == pytest.approx(size)
    assert {"wall", "glass", "dark"} <= set(world.materials)
    assert world.lengths.min() > 0.05


def test_lab_has_walls_off_the_axes():
    d = load_world("lab")
    e = d.ends - d.starts
    ang = np.degrees(np.arctan2(e[:, 1], e[:, 0])) % 90.0
    assert np.sum((ang > 5) & (ang < 85)) >= 2


def test_unknown_world_lists_the_known_ones():
    with pytest.raises(FuzzysegError, match="office, corridor, lab"):
        load_world("moon")


def test_world_from_a_path(tmp_path):
    path = tmp_path / "mine.json"
    save_line_map(load_world("office"), path)
    assert len(load_world(str(path))) == len(load_world("office"))
    with pytest.raises(FuzzysegError, match="no such file"):
        load_world(str(tmp_path / "nope.json"))
    assert WORLDS == ("office", "corridor", "lab")
