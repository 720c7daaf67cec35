"""The MCAP writer's direct chunk path writes the same file as ``mcap``'s add_message."""

from __future__ import annotations

import io

import numpy as np

from fuzzyseg_cli.io.container import McapOut, _fast_writer_checked


def _file(fast: bool) -> bytes:
    rng = np.random.default_rng(3)
    buf = io.BytesIO()
    out = McapOut(buf, summary_offsets=True)
    # on an mcap release the direct path was checked with, it must be taken (else the test
    # below compares add_message with itself); other releases fall back to add_message
    assert out._add_messages(iter(())) == _fast_writer_checked()
    if not fast:
        out._add_messages = lambda messages: False
    for k in range(400):  # > 2 MiB: several chunks; two channels, stamps with ties
        out.add_raw("/a" if k % 3 else "/b", "std_msgs/msg/String",
                    rng.bytes(int(rng.integers(0, 12_000))), 10**18 + 7 * (k // 2))
    stream = ((10**18 + 5 * k, "/c", "std_msgs/msg/String", "string data", bytes([k % 256]) * 9)
              for k in range(300))
    out.finish({"a.json": b"{}"}, {"m": {"k": "v"}}, 10**18, stream)
    return buf.getvalue()


def test_direct_chunk_writes_equal_add_message() -> None:
    fast, slow = _file(True), _file(False)
    assert len(fast) > 2 * 1024 * 1024
    assert fast == slow


def _ordered(streamed: bool) -> bytes:
    """Queued messages, then a series and a stream, then more queued ones, with ties."""
    buf = io.BytesIO()
    out = McapOut(buf, summary_offsets=False)
    out.add_raw("/a", "std_msgs/msg/String", b"a0", 10)
    out.add_raw("/a", "std_msgs/msg/String", b"a1", 20)
    stamps = np.array([10, 10, 20, 30, 30], dtype=np.int64)
    series = [bytes([k]) * 3 for k in range(len(stamps))]
    if streamed:
        out.add_series("/s", "std_msgs/msg/String", stamps, lambda i, j: series[i:j], block=2)
        out.add_stream([("/t", "std_msgs/msg/String")], ((int(t), 0, b"t%d" % t) for t in (5, 20)))
    else:
        for t, raw in zip(stamps, series, strict=True):
            out.add_raw("/s", "std_msgs/msg/String", raw, int(t))
        for t in (5, 20):
            out.add_raw("/t", "std_msgs/msg/String", b"t%d" % t, t)
    out.add_raw("/a", "std_msgs/msg/String", b"a2", 20)
    out.finish({}, {}, 0, iter([(20, "/in", "std_msgs/msg/String", "string data", b"in")]))
    return buf.getvalue()


def test_streamed_messages_are_written_as_if_queued() -> None:
    assert _ordered(True) == _ordered(False)
