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


# ------------------------------------------------------------ classifying 8-bit images
@pytest.mark.parametrize("seed", range(4))
def test_the_class_lookup_shortcuts_give_the_table_lookup(seed):
    """_lookup's comparison passes (no value, every value, one run of the image's span)
    classify every pixel as the table does, for random tables and spans."""
    from fuzzyseg_cli.io.rosmap import _lookup

    rng = np.random.default_rng(seed)
    for _ in range(500):
        table = np.zeros(256, dtype=bool)
        for _ in range(rng.integers(0, 4)):
            a = int(rng.integers(0, 256))
            table[a:int(rng.integers(a, 257))] = True
        lo = int(rng.integers(0, 256))
        hi = int(rng.integers(lo, 256))
        values = rng.integers(lo, hi + 1, size=(6, 7)).astype(np.uint8)
        values.flat[:2] = lo, hi
        got = _lookup(table, values, lo, hi)
        assert got.dtype == bool and got.flags.writeable
        np.testing.assert_array_equal(got, table[values])


def _pgm(tmp_path, img, name="m"):
    h, w = img.shape
    (tmp_path / f"{name}.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + img.tobytes())
    yaml = tmp_path / f"{name}.yaml"
    yaml.write_text(f"image: {name}.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    return yaml


def test_an_all_free_map_is_refused_before_its_cells_are_classified(tmp_path, monkeypatch):
    import fuzzyseg_cli.io.rosmap as rosmap

    yaml = _pgm(tmp_path, np.full((50, 60), 254, dtype=np.uint8))
    assert not read_ros_map(yaml).occupied.any()  # a valid map, read as such
    monkeypatch.setattr(rosmap, "_lookup", lambda *a: pytest.fail("cells classified"))
    with pytest.raises(FuzzysegError, match="no occupied cells"):
        read_ros_map(yaml, require_walls=True)
    with pytest.raises(FuzzysegError, match="no occupied cells"):
        load_map(yaml)


def test_a_mapped_image_reads_as_the_file_read_whole(tmp_path):
    """The P5 image is memory-mapped: same cells as reading the bytes; an empty image
    file (which cannot be mapped) is one error."""
    import fuzzyseg_cli.io.rosmap as rosmap

    rng = np.random.default_rng(1)
    img = rng.choice(np.array([0, 100, 205, 254], dtype=np.uint8), size=(40, 30))
    yaml = _pgm(tmp_path, img)
    m = read_ros_map(yaml)
    v = np.frombuffer((tmp_path / "m.pgm").read_bytes()[-img.size:], np.uint8).reshape(img.shape)
    occ, free = rosmap.occupancy_from_image(v.astype(float))
    np.testing.assert_array_equal(m.occupied, occ)
    np.testing.assert_array_equal(m.free, free)
    (tmp_path / "m.pgm").write_bytes(b"")
    with pytest.raises(FuzzysegError, match="truncated header"):
        read_ros_map(yaml)
