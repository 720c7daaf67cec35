"""The CLI's checks of an output path before any work (cli/options._refuse_same)."""

from __future__ import annotations

from collections import namedtuple

import pytest

import fuzzyseg_cli.cli.options as options
from fuzzyseg_cli.errors import FuzzysegError

Usage = namedtuple("Usage", "total used free")


def test_a_writable_folder_passes_and_keeps_no_probe(tmp_path):
    options._refuse_same(tmp_path / "sub" / "out.mcap", str(tmp_path / "in.mcap"))
    assert list(tmp_path.iterdir()) == []  # the probe file is gone, no folder was made


def test_a_folder_with_too_little_space_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(options.shutil, "disk_usage",
                        lambda p: Usage(10 << 20, 10 << 20, options.MIN_FREE_BYTES - 1))
    with pytest.raises(FuzzysegError, match=r"No space left on device: \d+ bytes free"):
        options._refuse_same(tmp_path / "out.mcap")
    assert list(tmp_path.iterdir()) == []


def test_a_folder_that_takes_no_file_is_one_error(tmp_path, monkeypatch):
    def refuse(**kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(options.tempfile, "mkstemp", refuse)
    with pytest.raises(FuzzysegError, match=r"out\.mcap: cannot write \(No space left"):
        options._refuse_same(tmp_path / "out.mcap")


def test_a_read_only_folder_is_refused(tmp_path, monkeypatch):
    """(As root every folder is writable, so the permission check is what is tested.)"""
    monkeypatch.setattr(options.os, "access", lambda path, mode: False)
    with pytest.raises(FuzzysegError, match=f"the folder {tmp_path} is not writable"):
        options._refuse_same(tmp_path / "new" / "out.mcap")


def test_the_output_may_not_be_an_input_or_a_folder(tmp_path):
    src = tmp_path / "in.mcap"
    src.write_bytes(b"x")
    with pytest.raises(FuzzysegError, match="the output is the input"):
        options._refuse_same(src, str(src))
    link = tmp_path / "link.mcap"
    link.symlink_to(src)
    with pytest.raises(FuzzysegError, match="the output is the input"):
        options._refuse_same(link, str(src))
    with pytest.raises(FuzzysegError, match="is a folder"):
        options._refuse_same(tmp_path, str(src))
