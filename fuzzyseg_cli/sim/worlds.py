"""The shipped simulation worlds: line maps in the docs/formats.md format (package data).

``office`` (12.5 × 9.1 m) and ``corridor`` (15.3 × 42.6 m) follow the paper's two
experiments (docs/method.md §6); ``lab`` (20 × 14 m, diagonal walls, rotated benches) is a third
layout for testing generalisation. Coordinates in metres, frame ``map``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ..errors import FuzzysegError
from ..io.linemap import line_map_from_json, load_line_map
from ..linemap import LineMap

WORLDS: tuple[str, ...] = ("office", "corridor", "lab")


def load_world(name_or_path: str) -> LineMap:
    """A shipped world by name (see :data:`WORLDS`), or any line-map JSON by path."""
    if name_or_path in WORLDS:
        ref = resources.files("fuzzyseg_cli").joinpath("worlds", f"{name_or_path}.json")
        return line_map_from_json(ref.read_text(encoding="utf-8"), f"world {name_or_path}")
    path = Path(name_or_path)
    if path.suffix.lower() == ".json" or path.exists():
        return load_line_map(path)
    raise FuzzysegError(f"unknown world {name_or_path!r} (known: {', '.join(WORLDS)}; "
                        "or give the path of a line-map JSON file)")


def world_name(name_or_path: str) -> str:
    """The name to record for a world: the shipped name, or the file's stem."""
    return name_or_path if name_or_path in WORLDS else Path(name_or_path).stem
