"""What a results file was made from: the input's digest, and the run metadata read back.

A batch run (``fuzzyseg localize LOG LOG ...``) records in the result's ``fuzzyseg.run``
metadata the SHA-256 of its input log, of its parameters and the fuzzyseg version
(docs/formats.md, "Localization results"); a rerun reads them back with
:func:`read_run_metadata` and skips results that match.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from mcap.reader import make_reader

from .results import RUN_METADATA

_CHUNK = 1 << 20  # bytes read at a time while hashing


def file_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file, or of a bag folder: every file below it, in name order,
    each preceded by its path relative to the folder. Raises ``OSError`` if unreadable."""
    path = Path(path)
    h = hashlib.sha256()
    files = [path] if not path.is_dir() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        if path.is_dir():
            h.update(f.relative_to(path).as_posix().encode() + b"\0")
        with open(f, "rb") as stream:
            while chunk := stream.read(_CHUNK):
                h.update(chunk)
    return h.hexdigest()


def read_run_metadata(path: str | os.PathLike[str]) -> dict[str, str] | None:
    """The ``fuzzyseg.run`` metadata of a results MCAP; ``None`` if the file is missing, is
    not a readable MCAP (e.g. cut short) or has no such record."""
    try:
        with open(path, "rb") as stream:
            for record in make_reader(stream).iter_metadata():
                if record.name == RUN_METADATA:
                    return dict(record.metadata)
    except Exception:  # noqa: BLE001 - any unreadable file just means "not up to date"
        return None
    return None
