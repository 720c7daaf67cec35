"""Reading users' text and YAML files with one-line errors."""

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


def read_yaml(path: str | os.PathLike[str], what: str) -> dict:
    """The mapping at the top of the YAML file ``path`` (``ruamel.yaml``, safe loader).

    ``what`` names the file in errors. Any YAML syntax is read (flow or block lists,
    comments); a document that is not a mapping is an error naming its first line.
    """
    from ruamel.yaml import YAML, YAMLError

    text = read_text(path, what)
    try:
        data = YAML(typ="safe", pure=True).load(text)
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise FuzzysegError(f"{path}: unreadable YAML{where} ({what})") from None
    if not isinstance(data, dict):
        raise FuzzysegError(f"{path}: unreadable YAML at line 1 (the {what} must be a mapping "
                            "of 'key: value' lines)")
    return data
