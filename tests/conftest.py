"""Test settings shared by the suite."""

import pytest
from hypothesis import settings

# numba compiles a kernel on its first call (cached afterwards): no per-example deadline
settings.register_profile("fuzzyseg", deadline=None)
settings.load_profile("fuzzyseg")


# Caches (fuzzyseg_cli/io/cache.py): compiled code in the user's folder (with the kernels
# `make install` built), set before any test module imports numba; cached arrays in a folder of the
# session's own, so that tests neither read nor fill the user's.
def _cache_env() -> None:
    import atexit
    import os
    import shutil
    import tempfile

    from fuzzyseg_cli.io import cache

    if not os.environ.get("NUMBA_CACHE_DIR"):
        folder = cache.numba_dir()
        if folder is not None:
            os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if os.environ.get("NUMBA_CACHE_DIR"):  # the installed kernels, as a run gets them
        from pathlib import Path

        cache.seed_compiled_code(Path(os.environ["NUMBA_CACHE_DIR"]))
    arrays = tempfile.mkdtemp(prefix="fuzzyseg-test-cache-")
    atexit.register(shutil.rmtree, arrays, ignore_errors=True)
    os.environ["FUZZYSEG_CACHE_DIR"] = arrays


_cache_env()


@pytest.fixture(autouse=True)
def _restore_cache_settings(monkeypatch):
    """A test that runs the CLI (which calls ``cache.configure``) leaves no trace."""
    import os

    from fuzzyseg_cli.io import cache

    monkeypatch.setattr(cache, "_enabled", cache._enabled)
    for name in ("NUMBA_CACHE_DIR", "FUZZYSEG_CACHE_DIR", "FUZZYSEG_NO_CACHE",
                 "FUZZYSEG_NO_INSTALLED_KERNELS"):
        if name in os.environ:
            monkeypatch.setenv(name, os.environ[name])
        else:
            monkeypatch.delenv(name, raising=False)


@pytest.fixture
def run(capsys):
    """The CLI in this process: ``run(args) -> (exit status, stdout, stderr)``; the
    arguments may be paths."""
    from fuzzyseg_cli.cli import main

    def call(args):
        rc = main([str(a) for a in args])
        out = capsys.readouterr()
        return rc, out.out, out.err

    return call
