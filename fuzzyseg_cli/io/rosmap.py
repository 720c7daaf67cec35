"""ROS ``map_server`` occupancy maps (YAML + PGM/PNG) turned into a line map.

The YAML keys read: ``image``, ``resolution`` [m/cell], ``origin`` ``[x, y, yaw]`` (the pose
of the lower-left pixel's lower-left corner in ``map``), ``negate``, ``occupied_thresh``,
``free_thresh``, ``mode`` (``trinary`` / ``scale`` / ``raw``). As in ``map_server``, a pixel
value ``v`` (0–255, colour averaged) has occupancy ``p = (255 − v) / 255`` (``v / 255`` with
``negate``); ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, else unknown. In
``raw`` mode ``v`` is the occupancy in percent (> 100: unknown). A transparent PNG pixel is
unknown. One deviation: in ``trinary`` mode without ``negate`` the value 205, which
``map_saver`` writes for unknown cells, is unknown whatever the thresholds (with
``free_thresh`` > 0.196, ``map_server`` itself would take it for free space).

Materials (docs/formats.md, "Map files"): ``map_server`` maps know no glass or dark
surfaces, so ``fuzzyseg export map`` writes each material's cells in a gray level of its own,
all of them occupied for ``map_server``, and names the levels in an extra YAML key
``fuzzyseg_materials: {wall: 0, glass: 40, dark: 80}``; ``map_server`` reads only its own
keys and ignores it. When the key is there, :func:`read_ros_map` gives each occupied cell
of one of those values its material.

The walls are traced into lines by :mod:`fuzzyseg_cli.mapping`.
"""

from __future__ import annotations

import math
import mmap
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..budget import check_pixels
from ..errors import FuzzysegError
from ..linemap import MATERIALS
from .files import read_yaml

MAP_SAVER_UNKNOWN = 205  # -, the pixel value map_saver writes for unknown cells
NO_WALLS = "the map has no occupied cells: no walls to trace"  # read_ros_map(require_walls)
MATERIALS_KEY = "fuzzyseg_materials"  # the YAML key naming each material's gray level
# pixel values of the materials as exported: all occupied for map_server, whose trinary
# threshold 0.65 takes every value below 89 for occupied
MATERIAL_LEVELS = {"wall": 0, "glass": 40, "dark": 80}
FREE_LEVEL = 254  # the pixel value of free cells, as map_saver writes them
BYTES_PER_PIXEL = 8  # bytes at peak per pixel of an 8-bit map (image, masks, edge masks)


# ----------------------------------------------------------------------------- reading
def _file_bytes(path: Path) -> bytes | mmap.mmap:
    """The file's bytes: mapped read-only when it can be (a regular, non-empty file: a
    400 MB map image is then not copied), else read."""
    try:
        with open(path, "rb") as f:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):  # empty, or not a regular file
        return path.read_bytes()


def _read_pgm(path: Path) -> np.ndarray:
    """A PGM (P5 binary or P2 text) as values scaled to 0–255, shape (rows, cols): an 8-bit
    image as its bytes (read-only), else floats."""
    data = _file_bytes(path)
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        m = re.compile(rb"\s*(#[^\n]*\n\s*)*([^\s#]+)").match(data, pos)
        if not m:
            raise FuzzysegError(f"{path}: not a PGM image (truncated header)")
        tokens.append(m.group(2))
        pos = m.end()
    magic = tokens[0]
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError:
        raise FuzzysegError(f"{path}: not a PGM image (bad header)") from None
    if magic not in (b"P5", b"P2") or width < 1 or height < 1 or not 0 < maxval < 65536:
        raise FuzzysegError(f"{path}: unsupported image format (only PGM P5/P2 and PNG)")
    count = width * height
    check_pixels(count, BYTES_PER_PIXEL, str(path))
    if magic == b"P5":
        pos += 1  # one whitespace byte ends the header
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        have = max(len(data) - pos, 0) // dtype.itemsize
        if have < count:
            raise FuzzysegError(f"{path}: PGM image is truncated ({have} of {count} pixels)")
        raw = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
        if dtype == np.uint8 and maxval == 255:  # kept as bytes: a 20000² map is 400 MB
            return raw.reshape(height, width)
        values = raw.astype(float)
    else:
        try:
            values = np.array(bytes(data[pos:]).split()[:count], dtype=float)
        except ValueError:
            raise FuzzysegError(f"{path}: PGM image has a non-numeric pixel") from None
        if values.size < count:
            raise FuzzysegError(f"{path}: PGM image is truncated ({values.size} of {count} "
                                "pixels)")
    return values.reshape(height, width) * (255.0 / maxval)


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Pixel values 0–255 (colour averaged), shape (rows, cols), and alpha 0–1 or None."""
    if not path.is_file():
        raise FuzzysegError(f"{path}: map image not found")
    suffix = path.suffix.lower()
    if suffix == ".pgm":
        return _read_pgm(path), None
    if suffix != ".png":
        raise FuzzysegError(f"{path}: unsupported image format {suffix or '(none)'!r} "
                            "(PGM or PNG)")
    import matplotlib.image as mpimg

    try:
        img = np.asarray(mpimg.imread(path), dtype=float)
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad file
        raise FuzzysegError(f"{path}: cannot read PNG image ({exc})") from None
    if img.max(initial=0.0) <= 1.0:
        img = img * 255.0
    if img.ndim == 2:
        return img, None
    alpha = img[..., 3] / 255.0 if img.shape[2] in (2, 4) else None
    colour = img[..., :3] if img.shape[2] >= 3 else img[..., :1]
    return colour.mean(axis=2), alpha


MAP_MODES = ("trinary", "scale", "raw")  # map_server's image interpretations


def occupancy_from_image(values: np.ndarray, *, mode: str = "trinary", negate: bool = False,
                         occupied_thresh: float = 0.65, free_thresh: float = 0.196,
                         alpha: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(occupied, free)`` boolean grids (rows, cols) from pixel values 0–255 (module doc)."""
    if isinstance(values, np.ndarray) and values.dtype == np.uint8:
        # one table for the 256 byte values: no float copy of a large image
        occ_lut, free_lut = occupancy_from_image(np.arange(256.0), mode=mode, negate=negate,
                                                 occupied_thresh=occupied_thresh,
                                                 free_thresh=free_thresh)
        lo, hi = (int(values.min()), int(values.max())) if values.size else (0, 0)
        occ, free = _lookup(occ_lut, values, lo, hi), _lookup(free_lut, values, lo, hi)
        if alpha is not None and mode != "raw":  # as below: alpha counts in image modes
            occ &= alpha >= 1.0
            free &= alpha >= 1.0
        return occ, free
    v = np.asarray(values, dtype=float)
    if mode == "raw":
        p = v / 100.0
        known = v <= 100.0
    elif mode in ("trinary", "scale"):
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        known = np.ones(v.shape, dtype=bool)
        if mode == "trinary" and not negate:
            known &= np.rint(v) != MAP_SAVER_UNKNOWN
        if alpha is not None:
            known &= alpha >= 1.0
    else:
        raise FuzzysegError(f"unsupported map mode {mode!r} ({', '.join(MAP_MODES)})")
    return known & (p > occupied_thresh), known & (p < free_thresh)




def _lookup(table: np.ndarray, values: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """``table[values]`` for a bool table over the 256 byte values, where the image's values
    span ``lo..hi``: a class that holds none or all of that span, or one run of it, is made
    by one comparison pass instead of a table lookup per pixel (several times faster; a
    20000² map is 400 M pixels). The same cells either way."""
    span = table[lo:hi + 1]
    if not span.any():
        return np.zeros(values.shape, dtype=bool)
    if span.all():
        return np.ones(values.shape, dtype=bool)
    edges = np.flatnonzero(np.diff(span.astype(np.int8)))  # where the class starts or ends
    if len(edges) > 2 or (len(edges) == 2 and not span[edges[0] + 1]):
        return table[values]  # more than one run: the lookup
    if len(edges) == 2:  # one run inside the span
        return (values > lo + edges[0]) & (values <= lo + edges[1])
    cut = lo + int(edges[0])
    return values > cut if span[-1] else values <= cut


@dataclass
class RosMap:
    """A ``map_server`` map: ``occupied``, ``free`` (rows, cols) bool, row 0 the top (highest
    y) as in the image; ``resolution`` [m/cell]; ``origin`` ``(x, y, yaw)`` of the lower-left
    cell's corner in ``map``. ``materials`` (rows, cols) int8, the index in
    :data:`~fuzzyseg_cli.linemap.MATERIALS` of each occupied cell (-1: none), or ``None``
    when the YAML has no ``fuzzyseg_materials`` key."""

    occupied: np.ndarray
    free: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    materials: np.ndarray | None = None


# ----------------------------------------------------------------------------- loading
def _is_number(value: object) -> bool:
    """A finite int or float (YAML's .inf and .nan are refused)."""
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value) and abs(value) < 1e9)


def read_ros_map(yaml_path: str | os.PathLike[str], *, require_walls: bool = False) -> RosMap:
    """Read a ROS ``map_server`` YAML and its image (module docstring). ``require_walls``:
    refuse a map without occupied cells; an 8-bit image none of whose pixel values is
    occupied is refused before its cells are classified."""
    path = Path(yaml_path)
    meta = read_yaml(path, "map YAML")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise FuzzysegError(f"{path}: unreadable map YAML (no '{key}')")
    image, res, origin = meta["image"], meta["resolution"], meta["origin"]
    if not isinstance(image, str) or not image:
        raise FuzzysegError(f"{path}: 'image' must be a file name")
    if not _is_number(res) or not res > 0:
        raise FuzzysegError(f"{path}: 'resolution' must be a positive finite number [m/cell]")
    if (not isinstance(origin, list) or len(origin) not in (2, 3)
            or not all(_is_number(v) for v in origin)):
        raise FuzzysegError(f"{path}: 'origin' must be [x, y, yaw], finite numbers")
    mode = str(meta.get("mode", "trinary"))
    if mode not in MAP_MODES:
        raise FuzzysegError(f"{path}: unsupported map mode {mode!r} ({', '.join(MAP_MODES)})")
    try:
        negate = bool(int(float(meta.get("negate", 0))))  # type: ignore[arg-type]
        occ_t = float(meta.get("occupied_thresh", 0.65))  # type: ignore[arg-type]
        free_t = float(meta.get("free_thresh", 0.196))  # type: ignore[arg-type]
        if not (0.0 <= free_t <= 1.0 and 0.0 <= occ_t <= 1.0):
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise FuzzysegError(f"{path}: 'negate', 'occupied_thresh' and 'free_thresh' must be "
                            "numbers (thresholds from 0 to 1)") from None
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    values, alpha = _read_image(image_path)
    if require_walls and values.dtype == np.uint8 and values.size:
        occ_lut = occupancy_from_image(np.arange(256.0), mode=mode, negate=negate,
                                       occupied_thresh=occ_t, free_thresh=free_t)[0]
        if not occ_lut[int(values.min()):int(values.max()) + 1].any():
            raise FuzzysegError(f"{path}: {NO_WALLS}")
    occupied, free = occupancy_from_image(values, mode=mode, negate=negate,
                                          occupied_thresh=occ_t, free_thresh=free_t,
                                          alpha=alpha)
    if require_walls and not occupied.any():
        raise FuzzysegError(f"{path}: {NO_WALLS}")
    o = (float(origin[0]), float(origin[1]), float(origin[2]) if len(origin) == 3 else 0.0)
    materials = None
    if MATERIALS_KEY in meta:
        materials = _material_cells(values, occupied, _material_levels(meta[MATERIALS_KEY],
                                                                        path))
    return RosMap(occupied, free, float(res), o, materials)


def _material_levels(levels: object, path: Path) -> dict[str, int]:
    """The ``fuzzyseg_materials`` mapping, checked: material name -> pixel value 0-255."""
    if (not isinstance(levels, dict) or not levels
            or not all(k in MATERIALS for k in levels)
            or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255
                       for v in levels.values())
            or len(set(levels.values())) != len(levels)):
        raise FuzzysegError(f"{path}: '{MATERIALS_KEY}' must map materials "
                            f"({', '.join(MATERIALS)}) to distinct pixel values 0-255")
    return dict(levels)


def _material_cells(values: np.ndarray, occupied: np.ndarray,
                    levels: dict[str, int]) -> np.ndarray:
    """Each occupied cell's material index (int8; -1: free, unknown, or another value)."""
    cells = np.full(occupied.shape, -1, dtype=np.int8)
    v = values if values.dtype == np.uint8 else np.rint(values)
    for name, level in levels.items():
        cells[occupied & (v == level)] = MATERIALS.index(name)
    return cells


# ----------------------------------------------------------------------------- writing
def write_ros_map(yaml_path: str | os.PathLike[str], cells: np.ndarray,
                  origin: tuple[float, float], resolution: float) -> Path:
    """Write a ``map_server`` map: ``yaml_path`` and a PGM beside it (same stem), atomically.

    ``cells`` (rows, cols) with row 0 at the bottom (``origin`` y): bool occupancy (as
    :meth:`LineMap.rasterise` gives it; occupied cells black, 0), or int material indices
    (as :meth:`LineMap.rasterise_materials` gives them; -1 free), written in the gray levels
    of :data:`MATERIAL_LEVELS` and named in the YAML's ``fuzzyseg_materials`` key. Free
    cells are 254; mode ``trinary``, thresholds as ``map_saver`` writes them. ``origin``
    (x, y) [m] is the lower-left corner, ``resolution`` [m/cell]. Returns the PGM's path.
    """
    from .atomic import atomic_path

    yaml_path = Path(yaml_path)
    pgm = yaml_path.with_suffix(".pgm")
    cells = np.asarray(cells)[::-1]  # top row first
    rows, cols = cells.shape
    extra = ""
    if cells.dtype == bool:
        pixels = np.where(cells, 0, FREE_LEVEL).astype(np.uint8)
    else:
        lut = np.array([MATERIAL_LEVELS[m] for m in MATERIALS] + [FREE_LEVEL], dtype=np.uint8)
        pixels = lut[np.where(cells >= 0, cells, len(MATERIALS))]
        extra = (f"{MATERIALS_KEY}: {{"
                 + ", ".join(f"{m}: {MATERIAL_LEVELS[m]}" for m in MATERIALS) + "}\n")
    with atomic_path(pgm) as tmp:
        tmp.write_bytes(f"P5\n# fuzzyseg export map\n{cols} {rows}\n255\n".encode()
                        + pixels.tobytes())
    text = (f"image: {pgm.name}\nmode: trinary\nresolution: {resolution:g}\n"
            f"origin: [{origin[0]:.6f}, {origin[1]:.6f}, 0.0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n" + extra)
    with atomic_path(yaml_path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return pgm
