"""The install-time build of the kernels (warmup.build_installed): built in a temporary
folder and renamed into place only when every step succeeded; other code's folders go."""

import os

import pytest

from fuzzyseg_cli import warmup
from fuzzyseg_cli.io import cache


@pytest.fixture
def root(tmp_path, monkeypatch):
    r = tmp_path / "_kernels"
    monkeypatch.setattr(cache, "installed_root", lambda: r)
    monkeypatch.delenv("FUZZYSEG_NO_INSTALLED_KERNELS", raising=False)
    return r


def _fake_steps(seen, rc=0):
    def run_steps(quiet=True):
        d = os.environ["NUMBA_CACHE_DIR"]
        seen.append((d, os.environ["FUZZYSEG_CACHE_DIR"], os.environ["FUZZYSEG_NO_CACHE"],
                     cache.installed_enabled()))
        os.makedirs(os.path.join(d, "grid_ab"), exist_ok=True)
        with open(os.path.join(d, "grid_ab", "k-1.py311.nbi"), "wb") as f:
            f.write(b"index")
        return rc
    return run_steps


def test_build_installed_renames_a_complete_build_into_place(root, monkeypatch, tmp_path):
    (root / "0.0.9-oldcode").mkdir(parents=True)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "users-numba"))
    seen = []
    monkeypatch.setattr(warmup, "run_steps", _fake_steps(seen))
    assert warmup.build_installed(quiet=True) == 0
    target = root / cache.code_id()
    assert (target / "grid_ab" / "k-1.py311.nbi").read_bytes() == b"index"
    assert sorted(p.name for p in root.iterdir()) == [target.name]  # old code and staging gone
    numba_dir, arrays, no_cache, installed = seen[0]
    assert numba_dir.startswith(str(root / ".build-"))  # compiled beside it, not in place
    assert not os.path.exists(arrays)  # the warm-up's arrays: a folder of its own, removed
    assert no_cache == "0" and not installed  # not seeded from an older build
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "users-numba")  # restored
    assert warmup.build_installed(quiet=True) == 0 and len(seen) == 1  # built already
    assert warmup.build_installed(force=True, quiet=True) == 0 and len(seen) == 2


def test_a_failed_build_installs_nothing(root, monkeypatch):
    seen = []
    monkeypatch.setattr(warmup, "run_steps", _fake_steps(seen, rc=3))
    assert warmup.build_installed(quiet=True) == 3
    assert seen and list(root.iterdir()) == []
    assert cache.installed_dir() is None


def test_warmup_steps_cover_the_commands_and_sensors():
    from pathlib import Path

    cmds = warmup.steps(Path("/tmp/x"))
    names = [c[0] for c in cmds]
    for name in ("simulate", "segments", "map", "localize"):
        assert name in names
    assert any("--sensors" in c and "laser" in c for c in cmds if c[0] == "localize")
