"""ROS map_server maps (YAML + PGM/PNG) to line maps: synthetic rooms and the Olin map."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.mapping import MIN_LENGTH, load_map, load_ros_map


def _datasets() -> Path:
    env = os.environ.get("FUZZYSEG_DATASETS")
    return Path(env) if env else Path(__file__).resolve().parents[1] / ".." / "shared" / "datasets"


OLIN = _datasets() / "maps" / "mac_1st_floor_final.yaml"

# a rectangular room, 6 m x 4 m, centred at CENTRE, turned by ROOM_YAW, walls 0.15 m thick
# (outside them: unknown), with a thin (~1-2 cell) wall across it at u = 0 from v = -2 to 0.8
CENTRE, ROOM_YAW, HALF_U, HALF_V, THICK = (5.0, 5.0), math.radians(25.0), 3.0, 2.0, 0.15
THIN_HALF, THIN_TOP = 0.03, 0.8
FREE, OCC, UNKNOWN = 254, 0, 205


def room_image(res: float = 0.05, size: int = 200, yaw: float = ROOM_YAW) -> np.ndarray:
    """The room as map_saver pixels, row 0 at the top; cell (r, c) centre at
    x = (c + 0.5) res, y = (size - r - 0.5) res in the image's own frame."""
    c, r = np.meshgrid(np.arange(size), np.arange(size))
    x, y = (c + 0.5) * res - CENTRE[0], (size - r - 0.5) * res - CENTRE[1]
    u = math.cos(yaw) * x + math.sin(yaw) * y
    v = -math.sin(yaw) * x + math.cos(yaw) * y
    img = np.full((size, size), UNKNOWN, dtype=np.uint8)
    inside = (np.abs(u) < HALF_U) & (np.abs(v) < HALF_V)
    walls = (np.abs(u) < HALF_U + THICK) & (np.abs(v) < HALF_V + THICK) & ~inside
    thin = (np.abs(u) < THIN_HALF) & (v > -HALF_V) & (v < THIN_TOP)
    img[inside] = FREE
    img[walls | thin] = OCC
    return img


def expected_lines(yaw: float = ROOM_YAW) -> list[tuple[np.ndarray, np.ndarray]]:
    """The walls a laser inside the room sees, as (start, end) in the image frame [m]."""
    cu, su = math.cos(yaw), math.sin(yaw)

    def world(u: float, v: float) -> np.ndarray:
        return np.array([CENTRE[0] + cu * u - su * v, CENTRE[1] + su * u + cu * v])

    return [(world(-HALF_U, -HALF_V), world(HALF_U, -HALF_V)),
            (world(HALF_U, -HALF_V), world(HALF_U, HALF_V)),
            (world(HALF_U, HALF_V), world(-HALF_U, HALF_V)),
            (world(-HALF_U, HALF_V), world(-HALF_U, -HALF_V)),
            (world(0.0, -HALF_V), world(0.0, THIN_TOP))]


def write_map(tmp: Path, img: np.ndarray, *, res: float = 0.05, origin=(0.0, 0.0, 0.0),
              negate: int = 0, fmt: str = "P5", name: str = "room") -> Path:
    h, w = img.shape
    if fmt == "P5":
        (tmp / f"{name}.pgm").write_bytes(b"P5\n# made by a test\n%d %d\n255\n" % (w, h)
                                          + img.astype(np.uint8).tobytes())
        image = f"{name}.pgm"
    elif fmt == "P2":
        body = "\n".join(" ".join(str(v) for v in row) for row in img)
        (tmp / f"{name}.pgm").write_text(f"P2\n{w} {h}\n255\n{body}\n")
        image = f"{name}.pgm"
    else:
        import matplotlib.image as mpimg

        mpimg.imsave(tmp / f"{name}.png", img, cmap="gray", vmin=0, vmax=255)
        image = f"{name}.png"
    yaml = tmp / f"{name}.yaml"
    yaml.write_text(f"image: {image}\nmode: trinary\nresolution: {res}\n"
                    f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]\nnegate: {negate}\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.25  # as map_saver writes it\n")
    return yaml


def _transform(p: np.ndarray, origin) -> np.ndarray:
    c, s = math.cos(origin[2]), math.sin(origin[2])
    return np.array([origin[0] + c * p[0] - s * p[1], origin[1] + s * p[0] + c * p[1]])


def _match(line_map, expected, tol: float) -> list[list[int]]:
    """For each expected wall, the segments lying along it (angle < 3°, both ends < tol)."""
    out = []
    for a, b in expected:
        d = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([-d[1], d[0]])
        hits = []
        for i, (s, e) in enumerate(zip(line_map.starts, line_map.ends, strict=True)):
            u = (e - s) / np.linalg.norm(e - s)
            if (abs(u[0] * d[1] - u[1] * d[0]) < math.sin(math.radians(3))
                    and abs((s - a) @ nrm) < tol and abs((e - a) @ nrm) < tol):
                hits.append(i)
        out.append(hits)
    return out


def _covered(line_map, idx, a, b) -> float:
    d = (b - a) / np.linalg.norm(b - a)
    spans = [sorted(((line_map.starts[i] - a) @ d, (line_map.ends[i] - a) @ d)) for i in idx]
    return sum(hi - lo for lo, hi in spans) / np.linalg.norm(b - a)


def test_rotated_room_gives_its_walls_and_nothing_outside(tmp_path):
    m = load_ros_map(write_map(tmp_path, room_image()))
    expected = expected_lines()
    hits = _match(m, expected, tol=0.06)
    for (a, b), idx in zip(expected, hits, strict=True):
        assert idx, f"no line along the wall {a} -> {b}"
        assert _covered(m, idx, a, b) > 0.85
    # the thin wall is one line, not its two sides; no line on the outer faces (unknown)
    assert len(hits[4]) == 1
    assert sorted(i for h in hits for i in h) == list(range(len(m)))
    # not axis-aligned: the walls keep the room's 25° turn
    ang = np.degrees(np.arctan2(*(m.ends - m.starts).T[::-1])) % 90
    assert np.all(np.minimum(np.abs(ang - 25), np.abs(ang - 25 - 90) % 90) < 2.0)


def test_segments_have_free_space_on_their_left(tmp_path):
    img = room_image()
    m = load_ros_map(write_map(tmp_path, img))
    d = m.ends - m.starts
    left = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]

    def pixels(p: np.ndarray) -> np.ndarray:
        return img[(200 - p[:, 1] / 0.05).astype(int), (p[:, 0] / 0.05).astype(int)]

    for t in (0.25, 0.5, 0.75):
        mid = m.starts + t * d
        assert np.all(pixels(mid + 0.06 * left) == FREE)
        # right of the line: the wall (the thin wall, 1-2 cells, may have free there too)
        assert np.sum(pixels(mid - 0.06 * left) == OCC) >= len(m) - 1


def test_origin_resolution_and_yaw_are_applied(tmp_path):
    origin = (-3.0, 2.0, 0.4)
    res = 0.04  # same image, smaller cells: the room shrinks by 0.8 in the image frame
    m = load_ros_map(write_map(tmp_path, room_image(), res=res, origin=origin))
    k = res / 0.05
    expected = [(_transform(a * k, origin), _transform(b * k, origin)) for a, b in expected_lines()]
    hits = _match(m, expected, tol=0.05)
    assert all(hits) and len(hits[4]) == 1
    lengths = sorted(m.lengths[[h[0] for h in hits[:4]]])
    assert lengths[-1] == pytest.approx(6.0 * k, abs=0.15)


def test_negate_p2_and_png_read_the_same_walls(tmp_path):
    ref = load_ros_map(write_map(tmp_path, room_image(), name="ref"))
    neg = room_image()
    neg = np.where(neg == UNKNOWN, 128, 255 - neg).astype(np.uint8)  # negate: 0 free, 255 occ
    variants = [write_map(tmp_path, neg, negate=1, name="neg"),
                write_map(tmp_path, room_image(), fmt="P2", name="p2"),
                write_map(tmp_path, room_image(), fmt="png", name="png")]
    for yaml in variants:
        m = load_ros_map(yaml)
        assert len(m) == len(ref), yaml.name
        assert np.allclose(np.sort(m.lengths), np.sort(ref.lengths), atol=0.05), yaml.name


def test_occupied_facing_unknown_only_gives_no_lines(tmp_path):
    img = np.full((60, 60), UNKNOWN, dtype=np.uint8)
    img[20:40, 10:50] = OCC  # a block in unexplored space: nobody has seen its faces
    assert len(load_ros_map(write_map(tmp_path, img))) == 0
    img[40:50, 10:50] = FREE  # now its south face borders free space
    m = load_ros_map(write_map(tmp_path, img))
    assert len(m) == 1
    assert m.lengths[0] == pytest.approx(40 * 0.05, abs=0.1)
    assert np.allclose(m.starts[0][1], (60 - 39.5) * 0.05, atol=0.01)


def test_load_map_dispatches_on_suffix(tmp_path):
    js = tmp_path / "m.json"
    js.write_text(json.dumps({"format": "fuzzyseg.line_map/1", "frame_id": "map",
                              "segments": [{"start": [0, 0], "end": [1, 0]}]}))
    assert len(load_map(js)) == 1
    assert len(load_map(write_map(tmp_path, room_image()))) >= 5
    with pytest.raises(FuzzysegError, match="unknown map format"):
        load_map(tmp_path / "m.txt")


def test_block_style_yaml_reads_the_same_map(tmp_path):
    """map YAML is YAML: a block-style origin list and comments read as the flow style does."""
    yaml = write_map(tmp_path, room_image())
    flow = load_ros_map(yaml)
    block_origin = "origin:\n  - 0\n  - 0.0  # x, y\n  - 0.0"
    text = yaml.read_text().replace("origin: [0.0, 0.0, 0.0]", block_origin)
    assert "- 0.0  # x, y" in text
    yaml.write_text("# saved by map_saver\n" + text)
    block = load_ros_map(yaml)
    np.testing.assert_array_equal(flow.starts, block.starts)
    np.testing.assert_array_equal(flow.ends, block.ends)


@pytest.mark.parametrize("case, words", [
    ("no_image", "room.pgm: map image not found"),
    ("bad_yaml", "room.yaml: unreadable YAML at line"),
    ("jpg", "unsupported image format '.jpg'"),
    ("truncated", "PGM image is truncated"),
    ("no_yaml", "missing.yaml: no such file"),
    ("bad_mode", "room.yaml: unsupported map mode 'colourful'"),
    ("bad_origin", "'origin' must be"),
])
def test_malformed_inputs_raise_one_line_errors(tmp_path, case, words):
    yaml = write_map(tmp_path, room_image())
    text = yaml.read_text()
    if case == "no_image":
        (tmp_path / "room.pgm").unlink()
    elif case == "bad_yaml":
        yaml.write_text("this is not a map\n" + text)
    elif case == "jpg":
        yaml.write_text(text.replace("room.pgm", "room.jpg"))
        (tmp_path / "room.jpg").write_bytes(b"\xff\xd8\xff")
    elif case == "truncated":
        pgm = tmp_path / "room.pgm"
        pgm.write_bytes(pgm.read_bytes()[:500])
    elif case == "no_yaml":
        yaml = tmp_path / "missing.yaml"
    elif case == "bad_mode":
        yaml.write_text(text.replace("trinary", "colourful"))
    elif case == "bad_origin":
        yaml.write_text(text.replace("origin: [0.0, 0.0, 0.0]", "origin: here"))
    with pytest.raises(FuzzysegError) as err:
        load_ros_map(yaml)
    assert "\n" not in str(err.value)
    assert words in str(err.value)


@pytest.mark.realdata
def test_olin_map_converts_to_tilted_walls():
    if not OLIN.is_file():
        pytest.skip(f"real-robot map not found under {OLIN.parent}")
    m = load_ros_map(OLIN)
    assert 60 <= len(m) <= 600
    assert m.lengths.sum() > 150.0  # 132 m with 0.3 m pieces dropped: pillars lost
    assert m.lengths.min() >= MIN_LENGTH
    # inside the image: 903 x 1706 cells of 3 cm from (-1.12, -39.4)
    x0, y0, x1, y1 = m.bounds()
    assert x0 >= -1.12 and y0 >= -39.4 and x1 <= -1.12 + 903 * 0.03 and y1 <= -39.4 + 1706 * 0.03
    ang = np.degrees(np.arctan2(*(m.ends - m.starts).T[::-1])) % 90
    off_axis = np.minimum(ang, 90 - ang) > 5
    assert off_axis.mean() > 0.5  # the building is not drawn along the image axes


def test_a_pillar_is_traced(tmp_path):
    """A 0.2 m square pillar in the room (4 x 4 cells of 5 cm) is a wall the laser sees: its
    free-side faces become lines (MIN_LENGTH), not dropped as clutter."""
    img = room_image()
    img[118:122, 78:82] = OCC  # x 3.9-4.1 m, y 3.9-4.1 m in the image frame, inside the room
    m = load_ros_map(write_map(tmp_path, img))
    mid = 0.5 * (m.starts + m.ends)
    near = np.hypot(mid[:, 0] - 4.0, mid[:, 1] - 4.0) < 0.2
    assert near.sum() >= 2
    assert np.all((m.lengths[near] >= MIN_LENGTH) & (m.lengths[near] < 0.3))
    plain = load_ros_map(write_map(tmp_path, room_image(), name="plain"))
    assert len(m) == len(plain) + near.sum()
