"""The on-disk cache: content keys, hits, atomic writes by several workers, the size cap,
versions, --no-cache and folders that cannot be written."""

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from fuzzyseg_cli.io import cache


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYSEG_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("FUZZYSEG_NO_CACHE", raising=False)
    monkeypatch.setattr(cache, "_enabled", None)
    return tmp_path / "c"


def test_content_key_follows_the_content():
    a = np.arange(6.0).reshape(2, 3)
    k = cache.content_key("band", a, {"x": 1.0, "y": [1, 2]})
    assert k == cache.content_key("band", a.copy(), {"y": [1, 2], "x": 1.0})
    assert k != cache.content_key("band", a.reshape(3, 2), {"x": 1.0, "y": [1, 2]})
    assert k != cache.content_key("band", a.astype(np.float32), {"x": 1.0, "y": [1, 2]})
    assert k != cache.content_key("band", a, {"x": 1.5, "y": [1, 2]})
    with pytest.raises(TypeError):
        cache.content_key(object())


def test_second_call_is_a_hit(folder):
    calls = []

    def build():
        calls.append(1)
        return {"a": np.arange(5), "b": np.ones((2, 2), np.float32)}

    first = cache.cached("demo", "k1", build)
    second = cache.cached("demo", "k1", build)
    assert len(calls) == 1
    assert second["b"].dtype == np.float32
    assert all(np.array_equal(first[n], second[n]) for n in first)
    assert list((folder / cache.code_id() / "demo").glob("*.npz"))


def _writer(args):
    path, seed = args
    os.environ["FUZZYSEG_CACHE_DIR"] = path
    rng = np.random.default_rng(0)  # every worker writes the same entry
    data = {"a": rng.random(200_000)}
    for _ in range(5):
        assert cache.store("race", "same", data)
        got = cache.load("race", "same")
        assert got is not None and np.array_equal(got["a"], data["a"])
    return seed


def test_several_workers_writing_at_once(folder):
    with ProcessPoolExecutor(4) as pool:
        assert sorted(pool.map(_writer, [(str(folder), i) for i in range(4)])) == [0, 1, 2, 3]
    d = folder / cache.code_id() / "race"
    assert [p.name for p in d.iterdir()] == ["same.npz"]  # no temporary file left


def test_size_cap_drops_least_recently_used(folder, monkeypatch):
    monkeypatch.setenv("FUZZYSEG_CACHE_MAX_MB", "2.5")
    for i in range(5):
        cache.store("cap", f"k{i}", {"a": np.zeros(125_000)})  # 1 MB each
        path = folder / cache.code_id() / "cap" / f"k{i}.npz"
        os.utime(path, (1000 + i, 1000 + i))
    cache.prune()
    left = sorted(p.stem for p in (folder / cache.code_id() / "cap").glob("*.npz"))
    assert left == ["k3", "k4"]


def test_new_version_starts_empty(folder, monkeypatch):
    cache.store("demo", "k", {"a": np.arange(3)})
    monkeypatch.setattr(cache, "__version__", "99.0")
    assert cache.load("demo", "k") is None
    cache.store("demo", "k2", {"a": np.arange(3)})
    assert sorted(p.name for p in folder.iterdir()) == [cache.code_id()]  # the old one is gone
    assert cache.code_id().startswith("99.0-")


def test_changed_source_changes_the_folder(tmp_path):
    """numba keys a kernel on its own file only: a helper it inlines from another file must
    still change the cache folder when edited."""
    (tmp_path / "grid").mkdir()
    (tmp_path / "grid" / "belief.py").write_text("def wrap(a):\n    return a\n")
    (tmp_path / "predict.py").write_text("x = 1\n")
    before = cache.source_hash(tmp_path)
    assert cache.source_hash(tmp_path) == before
    (tmp_path / "grid" / "belief.py").write_text("def wrap(a):\n    return -a\n")
    assert cache.source_hash(tmp_path) != before


def test_no_cache_computes_every_time(folder, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    numba_dir = cache.configure(use_cache=False)
    assert cache.cache_dir() is None
    assert os.environ["NUMBA_CACHE_DIR"] == str(numba_dir)
    assert not str(numba_dir).startswith(str(folder))
    calls = []
    for _ in range(2):
        cache.cached("demo", "k", lambda: calls.append(1) or {"a": np.arange(2)})
    assert len(calls) == 2
    assert not folder.exists()


def test_unwritable_folder_means_no_cache(tmp_path, monkeypatch):
    blocker = tmp_path / "home-is-a-file"
    blocker.write_text("")
    monkeypatch.setenv("FUZZYSEG_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(cache, "_enabled", None)
    assert cache.cache_dir() is None
    assert not cache.store("demo", "k", {"a": np.arange(2)})
    assert cache.cached("demo", "k", lambda: {"a": np.arange(2)})["a"].tolist() == [0, 1]
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert cache.configure().is_dir()  # numba gets a temporary folder instead


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_home_means_no_cache(tmp_path, monkeypatch):
    home = tmp_path / "home"
    home.mkdir()
    home.chmod(0o555)
    monkeypatch.delenv("FUZZYSEG_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setattr(cache, "_enabled", None)
    try:
        assert cache.cache_dir() is None
    finally:
        home.chmod(0o755)


def test_cli_no_cache_switch(folder, capsys):
    from fuzzyseg_cli.cli import main

    assert main(["--no-cache", "params"]) == 0
    assert "[grid]" in capsys.readouterr().out
    assert cache.cache_dir() is None


def test_blas_table_preloaded_without_scipy_linalg():
    """The BLAS table numba checks for is loaded without running scipy.linalg's __init__,
    and a later real import of scipy.linalg works and shares it."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from fuzzyseg_cli.io.cache import preload_blas_table\n"
        "assert preload_blas_table()\n"
        "assert 'scipy.linalg' not in sys.modules\n"
        "assert not preload_blas_table()\n"
        "import numpy as np, scipy.linalg\n"
        "import scipy.linalg.cython_blas as cb\n"
        "assert cb is sys.modules['scipy.linalg.cython_blas'] and cb.__pyx_capi__\n"
        "assert np.allclose(scipy.linalg.solve(2 * np.eye(2), np.ones(2)), 0.5)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
