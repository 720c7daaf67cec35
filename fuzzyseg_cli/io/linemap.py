"""Line-map files: the ``fuzzyseg.line_map/1`` JSON (docs/formats.md "Line map")."""

from __future__ import annotations

import json
import os

from ..errors import FuzzysegError
from ..linemap import LineMap, line_map_from_dict
from .atomic import write_text_atomic
from .files import read_text


def line_map_from_json(text: str, source: str = "line map") -> LineMap:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FuzzysegError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return line_map_from_dict(data, source)


def load_line_map(path: str | os.PathLike[str]) -> LineMap:
    """Read a line map JSON file."""
    return line_map_from_json(read_text(path, "line map"), str(path))


def save_line_map(line_map: LineMap, path: str | os.PathLike[str]) -> None:
    """Write a line map JSON file atomically."""
    write_text_atomic(path, line_map.to_json() + "\n")
