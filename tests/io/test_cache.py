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


# --- installed kernels (make install) copied into a run's numba folder -----------------

def _fake_installed(root, files):
    """An installed-kernels folder for this code under ``root``: ``files`` maps a path
    relative to it (``SUB/NAME``) to its bytes."""
    d = root / cache.code_id()
    for rel, data in files.items():
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_bytes(data)
    return d


KERNELS = {"grid_ab/predict.f-10.py311.nbi": b"index f", "grid_ab/predict.f-10.py311.1.nbc": b"f1",
           "grid_ab/predict.f-10.py311.2.nbc": b"f2", "grid_ab/update.g-5.py311.nbi": b"index g",
           "grid_ab/update.g-5.py311.1.nbc": b"g1", "io_cd/rosmap.h-7.py311.nbi": b"index h",
           "io_cd/rosmap.h-7.py311.1.nbc": b"h1"}


@pytest.fixture
def installed(tmp_path, monkeypatch):
    root = tmp_path / "pkg" / "_kernels"
    monkeypatch.setattr(cache, "installed_root", lambda: root)
    monkeypatch.delenv("FUZZYSEG_NO_INSTALLED_KERNELS", raising=False)
    return _fake_installed(root, KERNELS)


def _tree(d):
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in d.rglob("*")
            if p.is_file() and not p.name.startswith(".")}


def test_seed_copies_the_installed_kernels_once(installed, tmp_path):
    dest = tmp_path / "user" / "numba"
    assert cache.installed_dir() == installed
    assert cache.seed_compiled_code(dest) == len(KERNELS)
    assert _tree(dest) == KERNELS
    assert (dest / f".seeded-{cache.code_id()}").exists()
    assert not list(dest.rglob("*.tmp"))
    (dest / "grid_ab" / "update.g-5.py311.nbi").unlink()  # the marker: no second look
    assert cache.seed_compiled_code(dest) == 0
    assert not (dest / "grid_ab" / "update.g-5.py311.nbi").exists()
    assert cache.compiled_code_cached(dest)


def test_seed_never_replaces_the_users_own_entries(installed, tmp_path):
    dest = tmp_path / "numba"
    (dest / "grid_ab").mkdir(parents=True)
    (dest / "grid_ab" / "predict.f-10.py311.nbi").write_bytes(b"the user's index")
    (dest / "io_cd").mkdir()
    (dest / "io_cd" / "rosmap.h-7.py311.1.nbc").write_bytes(b"a data file, index not yet")
    assert cache.seed_compiled_code(dest) == 2  # g's index and data only
    got = _tree(dest)
    assert got["grid_ab/predict.f-10.py311.nbi"] == b"the user's index"
    assert "grid_ab/predict.f-10.py311.1.nbc" not in got
    assert got["grid_ab/update.g-5.py311.nbi"] == b"index g"
    assert got["grid_ab/update.g-5.py311.1.nbc"] == b"g1"
    assert got["io_cd/rosmap.h-7.py311.1.nbc"] == b"a data file, index not yet"
    assert "io_cd/rosmap.h-7.py311.nbi" not in got  # an index would point at foreign data


def test_installed_kernels_of_other_code_or_switched_off_are_not_used(installed, tmp_path,
                                                                      monkeypatch):
    monkeypatch.setattr(cache, "__version__", "99.0")  # a new version: another code_id
    assert cache.installed_dir() is None
    assert cache.seed_compiled_code(tmp_path / "a") == 0
    monkeypatch.undo()
    monkeypatch.setattr(cache, "installed_root", lambda: installed.parent)
    monkeypatch.setenv("FUZZYSEG_NO_INSTALLED_KERNELS", "1")
    assert cache.installed_dir() is None
    assert cache.seed_compiled_code(tmp_path / "b") == 0
    assert not (tmp_path / "b").exists()


def test_seed_into_a_folder_that_cannot_be_written_is_no_error(installed, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert cache.seed_compiled_code(blocker / "numba") == 0


def _seed(dest):
    return cache.seed_compiled_code(dest, source=cache.installed_root() / cache.code_id())


def test_seed_by_several_workers_at_once(installed, tmp_path, monkeypatch):
    dest = tmp_path / "numba"
    big = {k: bytes([i]) * 3_000_000 for i, k in enumerate(KERNELS)}  # slow enough to overlap
    _fake_installed(installed.parent, big)
    monkeypatch.setenv("FUZZYSEG_NO_INSTALLED_KERNELS", "0")
    with ProcessPoolExecutor(4) as pool:
        counts = list(pool.map(_seed, [dest] * 4))
    assert sum(counts) == len(big)  # every file made by exactly one worker
    assert _tree(dest) == big
    assert not list(dest.rglob("*.tmp"))


def test_configure_seeds_the_user_folder_and_the_no_cache_folder(installed, folder,
                                                                 monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    d = cache.configure()
    assert d == folder / cache.code_id() / "numba"
    assert _tree(d) == KERNELS
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    d = cache.configure(use_cache=False)  # --no-cache: the installed kernels, read only
    assert not str(d).startswith(str(folder))
    assert _tree(d) == KERNELS
    assert _tree(installed) == KERNELS


def test_installed_kernels_are_loaded_by_numba_not_compiled(tmp_path):
    """Real numba: a cache=True kernel compiled into one folder (as make install does) and
    copied by seed_compiled_code into an empty one is loaded from there, not compiled; an
    edited source file compiles again (numba's own check, which this relies on)."""
    import subprocess
    import sys

    mod = tmp_path / "kern.py"
    mod.write_text("import numba\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    code = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "from pathlib import Path\n"
        "from fuzzyseg_cli.io import cache\n"
        "if len(sys.argv) > 2:\n"
        "    cache.seed_compiled_code(Path(sys.argv[2]), source=Path(sys.argv[3]))\n"
        "import kern\n"
        "assert kern.twice(21) == 42\n"
        "s = kern.twice.stats\n"
        "print(s.cache_hits.get(kern.twice.signatures[0], 0), s.cache_misses.get("
        "kern.twice.signatures[0], 0))\n"
    )

    def run(numba_dir, *seed):
        env = {**os.environ, "NUMBA_CACHE_DIR": str(numba_dir)}
        out = subprocess.run([sys.executable, "-B", "-c", code, str(tmp_path), *seed], env=env,
                             capture_output=True, text=True, check=True).stdout.split()
        return int(out[0]), int(out[1])

    built = tmp_path / "installed"
    assert run(built) == (0, 1)  # compiled
    assert run(tmp_path / "empty") == (0, 1)  # an empty folder compiles
    user = tmp_path / "user"
    assert run(user, user, built) == (1, 0)  # seeded: loaded
    mod.write_text(mod.read_text().replace("2 * x", "3 * x + 0"))
    other = tmp_path / "user2"
    code = code.replace("== 42", "== 63")
    assert run(other, other, built) == (0, 1)  # edited source: the copy is not used


def test_link_copy_makes_a_file_once_and_tells_a_foreign_one(tmp_path):
    src = tmp_path / "src.nbc"
    src.write_bytes(b"compiled")
    dst = tmp_path / "dst.nbc"
    assert cache._link_copy(src, dst) is True and dst.read_bytes() == b"compiled"
    assert cache._link_copy(src, dst) is False  # another worker's identical copy
    dst.unlink()
    dst.write_bytes(b"the user's")
    assert cache._link_copy(src, dst) is None and dst.read_bytes() == b"the user's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dst.nbc", "src.nbc"]
