"""On-disk caches in the user's cache folder: compiled kernels and precomputed arrays.

Folder: ``$FUZZYSEG_CACHE_DIR``, else ``$XDG_CACHE_HOME/fuzzyseg``, else
``~/.cache/fuzzyseg``; everything goes into a subfolder named after the fuzzyseg version and
a hash of its source files (:func:`code_id`), so a new version, or changed code, starts empty
and :func:`prune` removes the other folders. The hash matters for compiled code: numba keys
a kernel on its own file only, so a kernel that inlines a helper from another file would
otherwise keep the helper's old code.

* **Arrays** (:func:`cached`): a named set of numpy arrays stored as ``KIND/KEY.npz`` under
  a content-hash key (:func:`content_key` of everything the arrays are computed from).
  Written to a temporary file in the same folder and renamed, so workers writing the same
  entry at once each leave a complete file and a reader never sees half of one. After
  each write the entries are pruned, least recently used first, to
  ``$FUZZYSEG_CACHE_MAX_MB`` (default :data:`DEFAULT_MAX_MB`).
* **Compiled code**: numba's cache (``cache=True`` kernels) goes to the ``numba``
  subfolder: :func:`configure` sets ``NUMBA_CACHE_DIR`` (before numba is imported) unless
  the user set it.
* **Installed kernels**: ``make install`` (``python -m fuzzyseg_cli.warmup``) compiles every
  kernel once into the package's own folder ``_kernels/CODE_ID/`` (:func:`installed_dir`),
  a numba cache folder built in a temporary folder and renamed when complete. A run whose
  numba folder lacks them gets them first (:func:`seed_compiled_code`): numba's index
  (``NAME-LINE.pyXY.nbi``) and data (``NAME-LINE.pyXY.N.nbc``) files are copied in, each
  to a temporary name and hard-linked to its own (so a file that is there already, the
  user's own, is never replaced), the data before the index; a function whose index or
  data is there already is left to numba. numba still checks every entry (its own version,
  a hash of the kernel's source file, its bytecode, the CPU), and the folder is keyed by
  :func:`code_id`, so edited code never runs an installed kernel of older code; it
  compiles, into the user's folder, as without them. ``FUZZYSEG_NO_INSTALLED_KERNELS=1``
  leaves them unused (a fully cold run).

No cache (``--no-cache``, ``FUZZYSEG_NO_CACHE=1``, or a folder that cannot be written, such
as a read-only home) is not an error: arrays are computed every time and numba uses a
temporary folder removed at exit, holding a copy of the installed kernels (they are part
of the installation, like a compiled extension, and are only read), so only kernels that
are not installed compile.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .. import __version__

DEFAULT_MAX_MB = 512.0  # MB of cached arrays kept (compiled code is not counted, ~20 MB)
NUMBA_SUBDIR = "numba"
INSTALLED_SUBDIR = "_kernels"  # the package's folder of installed kernels
SEEDED_PREFIX = ".seeded-"  # + code_id: a numba folder that got the installed kernels
_STALE_TMP_S = 3600.0  # s: temporary files and folders older than this are leftovers

_enabled: bool | None = None  # None: decided from the environment


def enabled() -> bool:
    """Whether caches are used: off with :func:`configure` ``(False)`` or
    ``FUZZYSEG_NO_CACHE`` set to anything but ``""``/``0``."""
    if _enabled is not None:
        return _enabled
    return os.environ.get("FUZZYSEG_NO_CACHE", "") in ("", "0")


def base_dir() -> Path:
    """The cache folder for every version (it may not exist)."""
    env = os.environ.get("FUZZYSEG_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "fuzzyseg"


def source_hash(root: Path) -> str:
    """A short SHA-256 hex key of every ``*.py`` file under ``root`` (paths and contents)."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        try:
            h.update(p.read_bytes())
        except OSError:
            pass
        h.update(b"\0")
    return h.hexdigest()[:12]


@functools.cache
def _package_hash() -> str:
    return source_hash(Path(__file__).resolve().parents[1])


def code_id() -> str:
    """The cache subfolder's name: ``VERSION-HASH``, the version and :func:`source_hash` of
    the installed package (about 2 ms, once per process)."""
    return f"{__version__}-{_package_hash()}"


def cache_dir() -> Path | None:
    """This code's cache folder (:func:`code_id`), created; ``None`` when caching is off or
    the folder cannot be written."""
    if not enabled():
        return None
    d = base_dir() / code_id()
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return d if os.access(d, os.W_OK | os.X_OK) else None


def content_key(*parts: object) -> str:
    """A SHA-256 hex key of ``parts``: arrays (dtype, shape, bytes), numbers, strings,
    bytes, and lists, tuples and dicts of them (dict keys sorted)."""
    h = hashlib.sha256()

    def feed(p: object) -> None:
        if isinstance(p, np.ndarray) or isinstance(p, np.generic):
            a = np.ascontiguousarray(p)
            h.update(f"A{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        elif isinstance(p, bytes):
            h.update(b"B%d:" % len(p) + p)
        elif isinstance(p, str):
            h.update(f"S{len(p)}:{p}".encode())
        elif isinstance(p, bool | int | float) or p is None:
            h.update(f"N{p!r};".encode())
        elif isinstance(p, dict):
            h.update(b"D")
            for k in sorted(p, key=str):
                feed(str(k))
                feed(p[k])
            h.update(b";")
        elif isinstance(p, list | tuple):
            h.update(b"L%d:" % len(p))
            for q in p:
                feed(q)
        else:
            raise TypeError(f"content_key: cannot hash a {type(p).__name__}")

    for part in parts:
        feed(part)
    return h.hexdigest()


def _entry(kind: str, key: str) -> Path | None:
    d = cache_dir()
    return None if d is None else d / kind / f"{key}.npz"


def load(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """The arrays stored under ``kind``/``key``, or ``None`` (absent, unreadable, caching off)."""
    path = _entry(kind, key)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception:  # noqa: BLE001 - a damaged entry is a miss
        return None
    try:
        os.utime(path)  # most recently used
    except OSError:
        pass
    return arrays


def store(kind: str, key: str, arrays: dict[str, np.ndarray]) -> bool:
    """Store ``arrays`` under ``kind``/``key`` atomically, then prune; ``False`` when not stored."""
    path = _entry(kind, key)
    if path is None:
        return False
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{key[:16]}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        return False
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    prune()
    return True


def cached(kind: str, key: str, build: Callable[[], dict[str, np.ndarray]]
           ) -> dict[str, np.ndarray]:
    """The arrays under ``kind``/``key``; built with ``build()`` and stored on a miss."""
    arrays = load(kind, key)
    if arrays is None:
        arrays = build()
        store(kind, key, arrays)
    return arrays


def max_bytes() -> int:
    """The size cap of the cached arrays [bytes] (``$FUZZYSEG_CACHE_MAX_MB``)."""
    try:
        mb = float(os.environ.get("FUZZYSEG_CACHE_MAX_MB", DEFAULT_MAX_MB))
    except ValueError:
        mb = DEFAULT_MAX_MB
    return int(max(mb, 0.0) * 1e6)


def prune(limit: int | None = None) -> None:
    """Remove the other versions' folders (another :func:`code_id`) and, of this one's
    arrays, the least recently used until they total at most ``limit`` bytes (default
    :func:`max_bytes`)."""
    d = cache_dir()
    if d is None:
        return
    limit = max_bytes() if limit is None else limit
    for other in d.parent.iterdir():
        if other != d and other.is_dir() and not other.name.startswith("."):
            shutil.rmtree(other, ignore_errors=True)
    _remove_stale_tmp(d.glob(f"{NUMBA_SUBDIR}/*/.*.tmp"))
    entries = []
    for p in d.glob("*/*.npz"):
        if p.parent.name == NUMBA_SUBDIR:
            continue
        try:
            st = p.stat()
        except OSError:
            continue
        entries.append((st.st_mtime, st.st_size, p))
    total = sum(e[1] for e in entries)
    for _, size, p in sorted(entries, key=lambda e: e[0]):
        if total <= limit:
            break
        try:
            p.unlink()
            total -= size
        except OSError:
            pass


def _remove_stale_tmp(paths) -> None:
    """Remove temporary files or folders older than an hour (left by a killed process)."""
    import time

    now = time.time()
    for p in paths:
        try:
            if now - p.lstat().st_mtime > _STALE_TMP_S:
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink()
        except OSError:
            pass


def numba_dir() -> Path | None:
    """Where numba's cache goes when :func:`configure` sets it (``None``: caching off)."""
    d = cache_dir()
    return None if d is None else d / NUMBA_SUBDIR


def configure(use_cache: bool = True) -> Path | None:
    """Decide the caches for this process; call before numba is imported.

    Sets ``NUMBA_CACHE_DIR`` to :func:`numba_dir` unless the user set it; without a cache,
    to a temporary folder removed at exit. Either way the installed kernels are copied in
    first when they are missing (:func:`seed_compiled_code`). Returns numba's cache folder.
    """
    global _enabled
    _enabled = bool(use_cache) and enabled()
    if os.environ.get("NUMBA_CACHE_DIR") and _enabled:
        d = Path(os.environ["NUMBA_CACHE_DIR"])
    else:
        d = numba_dir()
        if d is None:
            d = Path(tempfile.mkdtemp(prefix="fuzzyseg-numba-"))
            atexit.register(shutil.rmtree, d, ignore_errors=True)
        os.environ["NUMBA_CACHE_DIR"] = str(d)
    seed_compiled_code(d)
    return d


def installed_root() -> Path:
    """The package's folder of installed kernels, one subfolder per :func:`code_id` (it
    may not exist; not in git)."""
    return Path(__file__).resolve().parents[1] / INSTALLED_SUBDIR


def installed_enabled() -> bool:
    """Whether installed kernels are used: off with ``FUZZYSEG_NO_INSTALLED_KERNELS`` set
    to anything but ``""``/``0``."""
    return os.environ.get("FUZZYSEG_NO_INSTALLED_KERNELS", "") in ("", "0")


def installed_dir() -> Path | None:
    """This code's installed kernels (a numba cache folder, complete once it exists), or
    ``None``: not built for this code, or not used (:func:`installed_enabled`)."""
    if not installed_enabled():
        return None
    d = installed_root() / code_id()
    return d if d.is_dir() else None


def _link_copy(src: Path, dst: Path) -> bool | None:
    """Copy ``src`` to ``dst`` unless ``dst`` exists: written to a temporary name in
    ``dst``'s folder and hard-linked to ``dst`` (which fails, leaving ``dst`` alone, when
    another process made it first). True when this call made ``dst``; False when it was
    there with the same bytes (another worker's copy); None when it holds other bytes."""
    data = src.read_bytes()
    fd, tmp = tempfile.mkstemp(prefix=f".{dst.name[:40]}.", suffix=".tmp", dir=dst.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        try:
            os.link(tmp, dst)
            return True
        except FileExistsError:
            pass
        except OSError:  # a file system without hard links: rename, unless made meanwhile
            if not dst.exists():
                os.replace(tmp, dst)
                return True
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
    try:
        return False if dst.read_bytes() == data else None
    except OSError:
        return None


def seed_compiled_code(folder: Path, source: Path | None = None) -> int:
    """Copy the installed kernels (``source``, default :func:`installed_dir`) into the
    numba cache folder ``folder``; the number of files copied.

    Per function, the data files and then the index (:func:`_link_copy`: an existing file
    is never replaced; the index only when every data file holds the installed bytes); a
    function whose index or any data file is in ``folder`` already is skipped, as its
    entries are the user's own (numba validates and rewrites them). A
    marker ``.seeded-CODE_ID`` then makes later runs skip this (one ``stat``). Safe with
    several processes at once; any OS error (a read-only folder) just stops the copy.
    """
    src = installed_dir() if source is None else source
    if src is None or not src.is_dir():
        return 0
    marker = folder / f"{SEEDED_PREFIX}{code_id()}"
    if marker.exists():
        return 0
    copied = 0
    try:
        for index in sorted(src.glob("*/*.nbi")):
            sub = folder / index.parent.name
            stem = index.name[:-len(".nbi")]
            data = sorted(p for p in index.parent.iterdir()
                          if p.name.startswith(stem + ".") and p.name.endswith(".nbc"))
            if (sub / index.name).exists() or any((sub / p.name).exists() for p in data):
                continue
            sub.mkdir(parents=True, exist_ok=True)
            made = [_link_copy(p, sub / p.name) for p in data]
            copied += sum(m is True for m in made)
            if all(m is not None for m in made) and _link_copy(index, sub / index.name):
                copied += 1
        marker.touch()
    except OSError:
        pass
    return copied


def preload_blas_table() -> bool:
    """Load ``scipy.linalg.cython_blas`` (the BLAS function table, a small extension module)
    without running ``scipy.linalg``'s ``__init__``; True when it was loaded here.

    numba's first use of its cache (the first kernel call of a process) checks that BLAS is
    there with ``import scipy.linalg.cython_blas``, which imports all of ``scipy.linalg``
    (about 0.2-0.4 s CPU) although no fuzzyseg kernel calls BLAS. The module found in
    ``sys.modules`` satisfies that check; a later real ``import scipy.linalg`` uses the same
    module. Nothing happens when ``scipy.linalg`` is imported already or the file is not found.
    """
    import importlib.machinery
    import importlib.util
    import sys

    name = "scipy.linalg.cython_blas"
    if "scipy.linalg" in sys.modules or name in sys.modules:
        return False
    try:
        spec = importlib.util.find_spec("scipy")
        folders = list(spec.submodule_search_locations or []) if spec is not None else []
        for folder in folders:
            for suffix in importlib.machinery.EXTENSION_SUFFIXES:
                path = Path(folder) / "linalg" / f"cython_blas{suffix}"
                if path.is_file():
                    ext = importlib.util.spec_from_file_location(name, path)
                    module = importlib.util.module_from_spec(ext)
                    sys.modules[name] = module
                    try:
                        ext.loader.exec_module(module)
                    except BaseException:
                        del sys.modules[name]
                        raise
                    return True
    except (ImportError, OSError):
        return False
    return False


def compiled_code_cached(folder: Path | None) -> bool:
    """Whether ``folder`` holds compiled kernels already (numba index files)."""
    if folder is None or not folder.is_dir():
        return False
    return any(folder.rglob("*.nbi"))
