"""map_server maps written by `fuzzyseg export map` keep the materials (gray levels named
in an extra YAML key that map_server ignores); a plain map_server map reads as walls."""

from pathlib import Path

import numpy as np
import pytest

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.io.linemap import load_line_map
from fuzzyseg_cli.io.rosmap import MATERIALS_KEY, read_ros_map, write_ros_map
from fuzzyseg_cli.mapping import load_map

OFFICE = Path(__file__).resolve().parents[2] / "fuzzyseg_cli" / "worlds" / "office.json"


def distance_to(points, line_map):
    """(P,) distance of each point to the nearest segment of ``line_map``."""
    a, b = line_map.starts[None], line_map.ends[None]
    p = np.asarray(points)[:, None]
    d = b - a
    t = np.clip(((p - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1).min(axis=1)


@pytest.fixture
def exported(tmp_path):
    world = load_line_map(OFFICE)
    cells, origin = world.rasterise_materials(0.05)
    floor = tmp_path / "floor.yaml"
    write_ros_map(floor, cells, origin, 0.05)
    return world, cells, floor


def test_round_trip_keeps_glass_and_dark(exported):
    world, _, floor = exported
    back = load_map(floor)
    for material in ("glass", "dark"):
        theirs = back.select(back.materials == material)
        assert len(theirs) > 0
        ours = world.select(world.materials == material)
        # every original glass / dark segment is found again, as that material, by points
        # sampled along it (the flush edge of the dark box shares its cells with a wall)
        t = np.linspace(0.1, 0.9, 9)[:, None]
        for a, b in zip(ours.starts, ours.ends, strict=True):
            near = distance_to(a + t * (b - a), theirs) < 0.1
            assert near.all() or distance_to(a + t * (b - a), back.select(
                back.materials == "wall")).max() < 0.1
        assert theirs.lengths.sum() == pytest.approx(ours.lengths.sum(), rel=0.35)
    walls = back.select(back.materials == "wall")
    glass = world.select(world.materials == "glass")
    mid = 0.5 * (glass.starts + glass.ends)
    assert (distance_to(mid, walls) > 0.1).all()  # a pane is not a wall


def test_map_server_sees_every_material_occupied(exported):
    _, cells, floor = exported
    text = floor.read_text()
    assert f"{MATERIALS_KEY}: {{wall: 0, glass: 40, dark: 80}}" in text
    grid = read_ros_map(floor)  # the trinary rule of map_server, thresholds of the YAML
    assert np.array_equal(grid.occupied, (cells >= 0)[::-1])
    assert np.array_equal(grid.free, (cells < 0)[::-1])
    # nothing but our key beyond the ones map_server reads
    keys = {line.split(":")[0] for line in text.splitlines()}
    assert keys == {"image", "mode", "resolution", "origin", "negate", "occupied_thresh",
                    "free_thresh", MATERIALS_KEY}


def test_a_plain_map_server_map_reads_as_walls(exported):
    _, _, floor = exported
    plain = floor.with_name("plain.yaml")  # the same gray levels, without our key
    plain.write_text("".join(line + "\n" for line in floor.read_text().splitlines()
                             if not line.startswith(MATERIALS_KEY)))
    back = load_map(plain)
    assert len(back) > 20 and set(back.materials) == {"wall"}
    assert read_ros_map(plain).materials is None


def test_a_bool_grid_is_written_black_and_white_without_the_key(tmp_path):
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[5, 5:55] = occupied[35, 5:55] = occupied[5:36, 5] = occupied[5:36, 54] = True
    floor = tmp_path / "box.yaml"
    pgm = write_ros_map(floor, occupied, (0.0, 0.0), 0.1)
    assert MATERIALS_KEY not in floor.read_text()
    assert set(np.frombuffer(pgm.read_bytes()[-40 * 60:], np.uint8)) == {0, 254}
    assert set(load_map(floor).materials) == {"wall"}


@pytest.mark.parametrize("value", ["[0, 40]", "{wall: 0, glass: 0}", "{wall: 300}",
                                   "{steel: 10}", "{wall: 0.5}", "{}"])
def test_a_bad_materials_key_is_one_error(exported, value):
    _, _, floor = exported
    lines = [f"{MATERIALS_KEY}: {value}" if line.startswith(MATERIALS_KEY) else line
             for line in floor.read_text().splitlines()]
    floor.write_text("\n".join(lines) + "\n")
    with pytest.raises(FuzzysegError, match=MATERIALS_KEY):
        read_ros_map(floor)
