"""Reading users' text files with one-line errors."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import FuzzysegError


def read_text(path: str | os.PathLike[str], what: str) -> str:
    """The UTF-8 text of ``path``; ``what`` names the file in errors ("route", "line map")."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FuzzysegError(f"{path}: no such file (the {what})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FuzzysegError(f"{path}: cannot read {what} ({exc})") from None


def file_stem(path: str | os.PathLike[str]) -> str:
    """File name without ``.mcap``, ``.localized``, ``.log.gz`` endings; a bag folder's name."""
    name = Path(path).name
    for suffix in (".gz", ".log", ".mcap", ".localized", ".segments", ".db3"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return name or "log"
