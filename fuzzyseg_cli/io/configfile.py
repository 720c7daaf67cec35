"""Parameter files: ``--config FILE.toml`` and ``--set section.name=value`` on the defaults.

The parameters themselves, their defaults and units are :mod:`fuzzyseg_cli.config`.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..config import Config, apply_overrides, parse_set_options
from ..errors import FuzzysegError
from .files import read_text


def load_config(path: str | Path | None = None, sets: tuple[str, ...] | list[str] = ()) -> Config:
    """Defaults, then the TOML file at ``path`` (if any), then ``--set`` overrides."""
    config = Config()
    if path is not None:
        try:
            data = tomllib.loads(read_text(path, "config file"))
        except tomllib.TOMLDecodeError as exc:
            raise FuzzysegError(f"{path}: not valid TOML ({exc})") from None
        config = apply_overrides(config, data)
    if sets:
        config = apply_overrides(config, parse_set_options(sets))
    return config
