"""Every parameter of fuzzyseg, in one place, with its default and unit.

Each pipeline stage has one dataclass; :class:`Config` groups them. A TOML file
(``--config FILE``) overrides any of them by section, and ``--set section.name=value``
overrides single values from the command line::

    [laser]
    delta_max = 0.03      # m

    [grid]
    cell_size = 0.10      # m

Angles are given in degrees where the field name ends in ``_deg``; the code converts.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import FuzzysegError


@dataclass
class SimConfig:
    """The simulated robot, sensors and route (``fuzzyseg simulate``)."""

    duration: float = 180.0  # s, log length
    seed: int = 0


@dataclass
class LaserSegmentConfig:
    """Fuzzy segments from laser scans (SPEC §3.1)."""


@dataclass
class SonarSegmentConfig:
    """Fuzzy segments from the sonar ring buffer (SPEC §3.2)."""


@dataclass
class FusionConfig:
    """Collinearity, fusion and the local fuzzy segment map (SPEC §4)."""


@dataclass
class GridConfig:
    """The 2½-D fuzzy possibility grid (SPEC §5)."""

    cell_size: float = 0.10  # m


@dataclass
class Config:
    """All parameters, one section per pipeline stage."""

    sim: SimConfig = field(default_factory=SimConfig)
    laser: LaserSegmentConfig = field(default_factory=LaserSegmentConfig)
    sonar: SonarSegmentConfig = field(default_factory=SonarSegmentConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    grid: GridConfig = field(default_factory=GridConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return dataclasses.asdict(self)

    def flat(self) -> dict[str, str]:
        """``section.name`` -> value as a string (for MCAP metadata)."""
        return {f"{s}.{k}": str(v) for s, sec in self.to_dict().items() for k, v in sec.items()}


def _coerce(section: str, name: str, current: Any, value: Any) -> Any:
    where = f"{section}.{name}"
    try:
        if isinstance(current, bool):
            if isinstance(value, str):
                if value.lower() in ("1", "true", "yes", "on"):
                    return True
                if value.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError
            return bool(value)
        if isinstance(current, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(current, float):
            v = float(value)
            if math.isnan(v):
                raise ValueError
            return v
        if isinstance(current, tuple):
            if isinstance(value, str):
                value = [v for v in value.split(",") if v]
            return tuple(type(current[0])(v) for v in value) if current else tuple(value)
        return type(current)(value) if current is not None else value
    except (TypeError, ValueError):
        raise FuzzysegError(f"parameter {where}: cannot use {value!r} "
                            f"(expected {type(current).__name__})") from None


def apply_overrides(config: Config, overrides: dict[str, dict[str, Any]]) -> Config:
    """Return a copy of ``config`` with ``{section: {name: value}}`` applied, checked."""
    sections = {f.name for f in dataclasses.fields(config)}
    out = dataclasses.replace(config)
    for section, values in overrides.items():
        if section not in sections:
            raise FuzzysegError(f"unknown parameter section {section!r} "
                                f"(known: {', '.join(sorted(sections))})")
        if not isinstance(values, dict):
            raise FuzzysegError(f"parameter section {section!r} must be a table")
        sec = getattr(out, section)
        names = {f.name for f in dataclasses.fields(sec)}
        changes = {}
        for name, value in values.items():
            if name not in names:
                raise FuzzysegError(f"unknown parameter {section}.{name}")
            changes[name] = _coerce(section, name, getattr(sec, name), value)
        setattr(out, section, dataclasses.replace(sec, **changes))
    return out


def parse_set_options(items: tuple[str, ...] | list[str]) -> dict[str, dict[str, str]]:
    """Turn ``["grid.cell_size=0.05", ...]`` into ``{"grid": {"cell_size": "0.05"}}``."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not name:
            raise FuzzysegError(f"--set {item!r}: expected section.name=value")
        out.setdefault(section, {})[name] = value.strip()
    return out


def load_config(path: str | Path | None = None, sets: tuple[str, ...] | list[str] = ()) -> Config:
    """Defaults, then the TOML file at ``path`` (if any), then ``--set`` overrides."""
    config = Config()
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise FuzzysegError(f"{path}: no such config file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise FuzzysegError(f"{path}: not valid TOML ({exc})") from None
        config = apply_overrides(config, data)
    if sets:
        config = apply_overrides(config, parse_set_options(sets))
    return config
