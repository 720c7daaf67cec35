"""The MCAP container and ROS 2 bags: open, list, iterate raw messages, write.

:func:`open_bag` opens a bare ``.mcap`` file, a rosbag2 folder (``metadata.yaml`` + mcap
or sqlite3 ``.db3`` storage) or a ``.db3`` file; ``.db3`` carries no definitions and is
decoded with the ROS 2 Humble types. :class:`McapOut` writes MCAP with the ROS 2 profile:
CDR messages with their ``ros2msg`` definitions embedded (docs/formats.md).

Damaged files: a file that is not MCAP (bad magic) and a truncated MCAP file (no footer, or
the data ends inside a record) raise :class:`FuzzysegError`. We deliberately do not read
"what is intact" of a truncated log: a silently shortened log would give wrong durations
and metrics without anyone noticing. The message names ``pymcap-cli recover``, which
salvages the intact part into a new, valid file.
"""

from __future__ import annotations

import heapq
import io
import struct
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Message,
    MessageIndex,
    Metadata,
    Schema,
)
from mcap.stream_reader import (
    CRCValidationError,
    StreamReader,
    breakup_chunk,
    get_chunk_data_stream,
)
from mcap.writer import CompressionType, Writer

from .. import __version__
from ..errors import FuzzysegError
from .atomic import atomic_path
from .files import read_yaml
from .messages import msgdef_text, typestore, typestore_from_definitions

MAGIC = b"\x89MCAP0\r\n"
_U64 = struct.Struct("<Q")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MESSAGE_OPCODE = 0x05
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")  # opcode, length, then _MESSAGE_HEAD


def _chunk_data(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed and checked against its CRC (as ``mcap``'s
    ``breakup_chunk`` with ``validate_crc``)."""
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    return stream.read(size)


# /tf_static must be latched (transient local) for `ros2 bag play` to hand it to late
# subscribers; rosbag2 reads the QoS from this channel metadata key.
LATCHED_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  avoid_ros_namespace_conventions: false"
)
LATCHED_TOPICS = ("/tf_static", "/map", "/map/segments")



_CHECKED_MCAP = ((1, 2), (1, 6))  # the mcap releases whose Writer internals were checked


def _fast_writer_checked() -> bool:
    """True when the installed ``mcap`` is a release the direct chunk writer was checked
    with (its private Writer attributes); any other release takes ``add_message``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        major, minor = (int(x) for x in version("mcap").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return False
    return _CHECKED_MCAP[0] <= (major, minor) <= _CHECKED_MCAP[1]


class _PackedMessageIndex(MessageIndex):
    """A chunk's message index, written as ``mcap``'s ``MessageIndex.write`` writes it (the
    same bytes) with one pack of all its (time, offset) pairs instead of two writes each."""

    def write(self, stream: object) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(np.asarray(self.records, dtype="<u8").tobytes())
        stream.finish_record()


class McapOut:
    """An MCAP writer for ROS 2 CDR messages with embedded ``ros2msg`` schemas."""

    def __init__(self, stream: object, summary_offsets: bool) -> None:
        # Writer settings, checked with `pymcap-cli doctor` (see tests/io/test_log.py):
        # * `mcap` 1.6's Writer always writes SummaryOffset records for the AttachmentIndex
        #   and MetadataIndex groups, even when a file has no attachment or no metadata;
        #   doctor reports each such offset as an ERROR (SUMMARY_OFFSET_WITHOUT_GROUP). So
        #   summary offsets are written only when the file has both attachments and
        #   metadata; otherwise doctor notes only an "info" (MISSING_SUMMARY_OFFSETS), and
        #   the `mcap` and `rosbags` readers do not need the offsets (they read the summary
        #   section from the footer's summary_start).
        # * Message.sequence all zero is another doctor "info": we number messages per
        #   channel from 1, as rosbag2 does.
        # * Messages are written in log-time order, so players see monotonic time.
        # The rest are the defaults: zstd chunks of 1 MiB, chunk and message indexes,
        # statistics, CRCs.
        self.writer = Writer(stream, compression=CompressionType.ZSTD,
                             use_summary_offsets=summary_offsets)
        self.writer.start(profile="ros2", library=f"fuzzyseg {__version__}")
        self._store: object | None = None  # the type store, built on first use (~0.1 s)
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.sequence: dict[int, int] = {}
        self.pending: list[tuple[int, int, int, bytes]] = []
        # what was queued before each stream, and the streams, in the order they were given
        self._sources: list[Iterable[tuple[int, int, int, bytes]]] = []
        self._queued = 0

    @property
    def store(self) -> object:
        """The shared type store (:func:`~.messages.typestore`), for :meth:`add`."""
        if self._store is None:
            self._store = typestore()
        return self._store

    def channel(self, topic: str, typename: str, definition: str | None = None) -> int:
        """The channel of ``topic`` (registered on first use, with ``definition`` or our
        type store's ``ros2msg`` text of ``typename``)."""
        if topic not in self.channels:
            key = typename if definition is None else f"{typename}\n{definition}"
            if key not in self.schemas:
                text = msgdef_text(typename) if definition is None else definition
                self.schemas[key] = self.writer.register_schema(
                    name=typename, encoding="ros2msg", data=text.encode())
            typename = key
            meta = {"offered_qos_profiles": LATCHED_QOS} if topic in LATCHED_TOPICS else {}
            cid = self.writer.register_channel(topic=topic, message_encoding="cdr",
                                               schema_id=self.schemas[typename], metadata=meta)
            self.channels[topic] = cid
            self.sequence[cid] = 0
        return self.channels[topic]

    def add(self, topic: str, typename: str, msg: object, stamp_ns: int) -> None:
        self.add_raw(topic, typename, bytes(self.store.serialize_cdr(msg, typename)), stamp_ns)

    def add_raw(self, topic: str, typename: str, raw: bytes, stamp_ns: int) -> None:
        """Queue CDR bytes (with the encapsulation header) of a ``typename`` message."""
        cid = self.channel(topic, typename)
        self.pending.append((int(stamp_ns), self._queued, cid, raw))
        self._queued += 1

    def add_stream(self, topics: list[tuple[str, str]],
                   items: Iterable[tuple[int, int, bytes]]) -> None:
        """Messages made only as they are written: ``items`` yields (stamp [ns], k, CDR
        bytes) of ``topics[k]`` = (topic, type) in time order. Their channels are registered
        now; at equal stamps they come after what was queued before this call and before
        what is queued after it, as if they had been queued here one by one."""
        cids = [self.channel(topic, typename) for topic, typename in topics]
        self._sources.append(self.pending)
        self.pending = []
        self._sources.append((int(stamp), 0, cids[k], raw) for stamp, k, raw in items)

    def add_series(self, topic: str, typename: str, stamps_ns: np.ndarray,
                   pack: Callable[[int, int], list[bytes]], block: int = 8192) -> None:
        """One message per stamp of ``stamps_ns``; ``pack(i, j)`` gives the CDR bytes of
        messages ``i`` to ``j``. Packed a block at a time as they are written when the stamps
        are in time order (else all at once, queued)."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if len(stamps) == 0:
            return
        if np.any(np.diff(stamps) < 0):
            for stamp, raw in zip(stamps, pack(0, len(stamps)), strict=True):
                self.add_raw(topic, typename, raw, int(stamp))
            return

        def items() -> Iterator[tuple[int, int, bytes]]:
            for i in range(0, len(stamps), block):
                j = min(i + block, len(stamps))
                for stamp, raw in zip(stamps[i:j].tolist(), pack(i, j), strict=True):
                    yield stamp, 0, raw

        self.add_stream([(topic, typename)], items())

    def _add_messages(self, messages: Iterator[tuple[int, int, int, bytes]]) -> bool:
        """Write ``messages`` straight into the ``mcap`` writer's chunks: the same records,
        statistics and message indexes as ``Writer.add_message``, without a ``Message``
        object and five small writes per message. Returns False (nothing consumed) when the
        writer's internals are not those of the ``mcap`` versions this was checked with."""
        if not _fast_writer_checked():
            return False
        w = self.writer
        stats = getattr(w, "_Writer__statistics", None)
        chunk_size = getattr(w, "_Writer__chunk_size", None)
        finalize = getattr(w, "_Writer__finalize_chunk", None)
        if (stats is None or chunk_size is None or finalize is None
                or getattr(w, "_Writer__chunk_builder", None) is None
                or not hasattr(w._Writer__chunk_builder, "record_writer")):
            return False
        counts = stats.channel_message_counts
        sequence = self.sequence
        head = _MESSAGE_RECORD.pack
        builder = w._Writer__chunk_builder
        indices = builder.message_indices  # cleared, not replaced, when a chunk is written
        buf = builder.record_writer._buffer
        # the statistics and the open chunk's fields, kept in locals and written back before
        # a chunk is finished and at the end
        total, first, last = stats.message_count, stats.message_start_time, stats.message_end_time
        n_chunk, c_first, c_last = (builder.num_messages, builder.message_start_time,
                                    builder.message_end_time)
        for stamp, _, cid, raw in messages:
            seq = sequence[cid] = sequence[cid] + 1
            if total == 0 or stamp < first:
                first = stamp
            if stamp > last:
                last = stamp
            counts[cid] += 1
            total += 1
            if n_chunk == 0 or stamp < c_first:
                c_first = stamp
            if stamp > c_last:
                c_last = stamp
            index = indices.get(cid)
            if not index:
                index = indices[cid] = _PackedMessageIndex(channel_id=cid, records=[])
            offset = buf.tell()
            index.records.append((stamp, offset))
            n_chunk += 1
            buf.write(head(_MESSAGE_OPCODE, 22 + len(raw), cid, seq, stamp, stamp))
            buf.write(raw)
            if offset + 31 + len(raw) > chunk_size:
                stats.message_count, stats.message_start_time, stats.message_end_time = \
                    total, first, last
                builder.num_messages, builder.message_start_time, builder.message_end_time = \
                    n_chunk, c_first, c_last
                finalize()
                n_chunk, c_first, c_last = (builder.num_messages, builder.message_start_time,
                                            builder.message_end_time)
                buf = builder.record_writer._buffer
        stats.message_count, stats.message_start_time, stats.message_end_time = total, first, last
        builder.num_messages, builder.message_start_time, builder.message_end_time = \
            n_chunk, c_first, c_last
        return True

    def finish(self, attachments: dict[str, bytes], metadata: dict[str, dict[str, str]],
               stamp_ns: int, stream: Iterable[tuple[int, str, str, str, bytes]] = ()) -> None:
        """Write the queued messages merged in log-time order with ``stream``: (stamp [ns],
        topic, type, definition, CDR bytes) in time order, written as they come (a copied
        log is never held in memory)."""
        sources = [*self._sources, self.pending]
        for queued in sources:
            if isinstance(queued, list):
                queued.sort(key=lambda p: (p[0], p[1]))
        def streamed() -> Iterator[tuple[int, int, int, bytes]]:
            cids: dict[str, int] = {}  # topic -> channel, registered at its first message
            for stamp, topic, typename, definition, raw in stream:
                cid = cids.get(topic)
                if cid is None:
                    cid = cids[topic] = self.channel(topic, typename, definition)
                yield stamp, -1, cid, raw

        # at equal stamps: the copied log first, then our messages in the order given
        merged = heapq.merge(*sources, streamed(), key=lambda p: (p[0], p[1] >= 0))
        if not self._add_messages(merged):
            for stamp, _, cid, raw in merged:
                seq = self.sequence[cid] = self.sequence[cid] + 1
                self.writer.add_message(cid, log_time=stamp, data=raw, publish_time=stamp,
                                        sequence=seq)
        for name, data in attachments.items():
            self.writer.add_attachment(create_time=int(stamp_ns), log_time=int(stamp_ns),
                                       name=name, media_type="application/json", data=data)
        for name, values in metadata.items():
            self.writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})
        self.writer.finish()


def write_mcap(path: str | Path, fill: callable, attachments: dict[str, bytes],
                metadata: dict[str, dict[str, str]], stamp_ns: int,
                stream: Iterable[tuple[int, str, str, str, bytes]] = ()) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as out_file:
        out = McapOut(out_file, summary_offsets=bool(attachments) and bool(metadata))
        fill(out)
        out.finish(attachments, metadata, stamp_ns, stream)


class Bag:
    """One opened log: its topics and a way to iterate and decode its messages."""

    kind = ""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[str, str] = {}  # topic -> message type
        self.counts: dict[str, int] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.attachments: list[tuple[str, int]] = []
        self.metadata_names: list[str] = []

    def read_raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """Yield (topic, log time [ns], CDR bytes) of ``topics``."""
        raise NotImplementedError

    def decode(self, raw: bytes, topic: str) -> object:
        """The message of ``topic`` that ``raw`` encodes."""
        raise NotImplementedError

    def read_raw_ordered(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """As :meth:`read_raw`, in log-time order."""
        return self.read_raw(topics)

    def definition(self, topic: str) -> str:
        """The ``ros2msg`` text of ``topic``'s type (as embedded in the file, if it is)."""
        return self.store.generate_msgdef(self.topics[topic], ros_version=2)[0]

    def encode(self, msg: object, topic: str) -> bytes:
        """CDR bytes of a message of ``topic``'s type."""
        return bytes(self.store.serialize_cdr(msg, self.topics[topic]))

    def read(self, topics: set[str]) -> Iterator[tuple[str, int, object]]:
        """Yield (topic, log time [ns], decoded message) of ``topics``."""
        for topic, log_time, raw in self.read_raw(topics):
            yield topic, log_time, self.decode(raw, topic)

    def attachment(self, name: str) -> bytes | None:
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        return {}

    def verify(self, chunks: bool = True) -> None:
        """Check the file's integrity (CRCs) beyond what opening it checks."""

    def dropped(self) -> tuple[int, int, list[str]]:
        return 0, 0, []

    def close(self) -> None:
        pass

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class McapFile:
    """One MCAP file: indexed access through its summary, or a sequential scan without one.

    Integrity (docs/formats.md "Exit codes"): the summary's CRC is checked on opening; every
    chunk's CRC as its messages are read; the data section's CRC by :meth:`verify`. A
    mismatch is a :class:`FuzzysegError` naming the chunk's time range, unless ``salvage``:
    then bad chunks are skipped and counted in ``dropped_chunks`` / ``dropped_ranges``.
    A pipe or FIFO (``-``, ``/dev/stdin``, ``<(cat log.mcap)``) is read into memory first.
    """

    def __init__(self, path: Path, salvage: bool = False) -> None:
        self.path = path
        self.salvage = salvage
        self.dropped_chunks = 0
        self.dropped_messages = 0  # counted from the chunk indexes' message indexes
        self.dropped_ranges: list[str] = []
        self._seen_bad: set[int] = set()
        try:
            self.stream = open(path, "rb")  # noqa: SIM115 - closed by close()
            if not self.stream.seekable():  # a pipe: MCAP needs seeking, so hold it in memory
                data = self.stream.read()
                self.stream.close()
                self.stream = io.BytesIO(data)
            size = self.stream.seek(0, io.SEEK_END)
            self.stream.seek(0)
        except IsADirectoryError:
            raise FuzzysegError(f"{path}: a folder, not an MCAP file") from None
        except OSError as exc:
            raise FuzzysegError(f"{path}: cannot open ({exc.strerror or exc})") from None
        self.size = size
        head = self.stream.read(len(MAGIC))
        if head != MAGIC:
            self.stream.close()
            hint = ("; ROS 1 bags are not supported: convert it with `rosbags-convert`"
                    if path.suffix == ".bag" else "")
            raise FuzzysegError(f"{path}: not an MCAP file (bad magic){hint}")
        self.stream.seek(max(0, size - len(MAGIC)))
        complete = size > 2 * len(MAGIC) and self.stream.read(len(MAGIC)) == MAGIC
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = defaultdict(int)
        self.start_ns = self.end_ns = 0
        self.attachments: list[tuple[str, int]] = []
        self.metadata_names: list[str] = []
        self.summary = None
        self.reader = None
        self.footer: Footer | None = None
        if complete:
            self.stream.seek(0)
            self.reader = make_reader(self.stream)
            try:
                self.summary = self.reader.get_summary()
                self._check_summary_crc()
            except FuzzysegError:
                if not salvage:
                    raise
                self.summary = None
            except Exception:  # noqa: BLE001 - McapError, struct.error, ValueError...
                if not salvage:
                    raise FuzzysegError(f"{path}: damaged MCAP file (its footer or summary "
                                        "cannot be read); --salvage reads it record by record"
                                        ) from None
                self.summary = None
        if self.summary is not None and (self.summary.chunk_indexes
                                         or (self.summary.statistics is not None
                                             and self.summary.statistics.message_count == 0)):
            self._from_summary()
        else:
            self._scan(size)

    def _check_summary_crc(self) -> None:
        """The footer's CRC of the summary section (0: the writer wrote none)."""
        self.stream.seek(self.size - len(MAGIC) - FOOTER_BODY)
        body = self.stream.read(FOOTER_BODY)
        summary_start, _, crc = struct.unpack("<QQI", body[9:])
        self.footer = Footer(summary_start, 0, crc)
        if crc == 0 or summary_start == 0:
            return
        if summary_start > self.size:
            raise FuzzysegError(f"{self.path}: damaged MCAP footer (summary offset past the "
                                "end); --salvage reads it record by record")
        self.stream.seek(summary_start)
        data = self.stream.read(self.size - len(MAGIC) - 4 - summary_start)
        if zlib.crc32(data) != crc:
            raise FuzzysegError(f"{self.path}: the MCAP summary fails its CRC check (the file "
                                "is corrupted); --salvage reads it record by record")

    def _from_summary(self) -> None:
        s = self.summary
        self.schemas = dict(s.schemas)
        self.channels = dict(s.channels)
        self.attachments = [(a.name, a.data_size) for a in s.attachment_indexes]
        self.metadata_names = [m.name for m in s.metadata_indexes]
        self.messages = None
        if s.statistics is not None:
            self.counts.update(s.statistics.channel_message_counts)
            self.start_ns = s.statistics.message_start_time
            self.end_ns = s.statistics.message_end_time
        else:
            times = [(c.message_start_time, c.message_end_time) for c in s.chunk_indexes]
            self.start_ns = min(t[0] for t in times)
            self.end_ns = max(t[1] for t in times)
            for cid, _, _ in self.iter_raw(set(self.channels)):
                self.counts[cid] += 1

    def _bad_chunk(self, key: int, t0: int, t1: int, what: str) -> None:
        """A chunk that fails its check: an error, or (salvage) counted and skipped."""
        base = self.start_ns or t0
        span = f"{(t0 - base) / 1e9:.2f}-{(t1 - base) / 1e9:.2f} s"
        if not self.salvage:
            raise FuzzysegError(f"{self.path}: the chunk of messages at {span} into the log "
                                f"{what} (the file is corrupted); --salvage skips bad chunks")
        if key not in self._seen_bad:
            self._seen_bad.add(key)
            self.dropped_chunks += 1
            self.dropped_ranges.append(span)

    def _count_indexed(self, ci: object) -> int:
        """Messages in the chunk of chunk index ``ci``, from its message index records."""
        total = 0
        for offset in ci.message_index_offsets.values():
            try:
                self.stream.seek(offset + 1 + 8 + 2)
                total += struct.unpack("<I", self.stream.read(4))[0] // 16
            except (OSError, struct.error):
                pass
        return total

    def _chunk_records(self, chunk: Chunk, key: int) -> list:
        try:
            return breakup_chunk(chunk, validate_crc=True)
        except CRCValidationError:
            self._bad_chunk(key, chunk.message_start_time, chunk.message_end_time,
                            "fails its CRC check")
        except Exception:  # noqa: BLE001 - zstd, lz4, struct errors from a damaged chunk
            self._bad_chunk(key, chunk.message_start_time, chunk.message_end_time,
                            "cannot be decompressed")
        return []

    def _chunk_messages(self, chunk: Chunk, key: int, channel_ids: set[int]
                        ) -> list[tuple[int, int, bytes]]:
        """``(channel id, log time, data)`` of the chunk's messages on ``channel_ids``, in
        file order: :meth:`_chunk_records` without building a record object per message
        (the same checks: CRC, decompression, records that overrun the chunk)."""
        try:
            data = _chunk_data(chunk)
        except CRCValidationError:
            self._bad_chunk(key, chunk.message_start_time, chunk.message_end_time,
                            "fails its CRC check")
            return []
        except Exception:  # noqa: BLE001 - zstd, lz4 errors from a damaged chunk
            self._bad_chunk(key, chunk.message_start_time, chunk.message_end_time,
                            "cannot be decompressed")
            return []
        out: list[tuple[int, int, bytes]] = []
        pos, end = 0, len(data)
        try:
            while pos < end:
                opcode = data[pos]
                (length,) = _U64.unpack_from(data, pos + 1)
                body = pos + 9
                pos = body + length
                if pos > end:
                    raise EOFError
                if opcode == _MESSAGE_OPCODE:
                    cid, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, body)
                    if length < _MESSAGE_HEAD.size:
                        raise EOFError
                    if cid in channel_ids:
                        out.append((cid, log_time, data[body + _MESSAGE_HEAD.size:pos]))
        except Exception:  # noqa: BLE001 - struct errors, a record past the chunk's end
            self._bad_chunk(key, chunk.message_start_time, chunk.message_end_time,
                            "cannot be decompressed")
            return []
        return out

    def _scan(self, size: int) -> None:
        """Read every record in file order; a file that ends early is truncated."""
        self.messages: list[Message] = []
        self.attachment_data: dict[str, bytes] = {}
        self.metadata_records: dict[str, dict[str, str]] = {}
        self.stream.seek(0)
        footer = False
        offset = 0
        try:
            for rec in StreamReader(self.stream, emit_chunks=True).records:
                offset += 1
                recs = self._chunk_records(rec, offset) if isinstance(rec, Chunk) else [rec]
                for r in recs:
                    if isinstance(r, Schema):
                        self.schemas[r.id] = r
                    elif isinstance(r, Channel):
                        self.channels[r.id] = r
                    elif isinstance(r, Message):
                        self.messages.append(r)
                    elif isinstance(r, Attachment):
                        self.attachment_data[r.name] = r.data
                        self.attachments.append((r.name, len(r.data)))
                    elif isinstance(r, Metadata):
                        self.metadata_records[r.name] = dict(r.metadata)
                        self.metadata_names.append(r.name)
                    elif isinstance(r, Footer):
                        footer = True
        except FuzzysegError:
            raise
        except Exception:  # noqa: BLE001 - struct.error, EOFError, McapError, zstd...
            if not self.salvage:
                raise FuzzysegError(
                    f"{self.path}: truncated MCAP file or damaged record (a record cannot be read "
                    f"within its {size} bytes); salvage the intact part with --salvage or "
                    "`pymcap-cli recover`") from None
            footer = True
            self.dropped_chunks += 1
            self.dropped_ranges.append("the rest of the file")
        if not footer:
            raise FuzzysegError(
                f"{self.path}: truncated MCAP file (no footer after {size} bytes); salvage "
                "the intact part with `pymcap-cli recover`")
        self.messages = [m for m in self.messages if m.channel_id in self.channels]
        for m in self.messages:
            self.counts[m.channel_id] += 1
        if self.messages:
            self.start_ns = min(m.log_time for m in self.messages)
            self.end_ns = max(m.log_time for m in self.messages)

    def iter_raw(self, channel_ids: set[int], ordered: bool = False
                 ) -> Iterator[tuple[int, int, bytes]]:
        if self.messages is not None:
            msgs = sorted(self.messages, key=lambda m: m.log_time) if ordered else self.messages
            for m in msgs:
                if m.channel_id in channel_ids:
                    yield m.channel_id, m.log_time, m.data
            return
        if not channel_ids:
            return
        # chunk by chunk (one decompressed at a time), each checked against its CRC; in
        # log-time order with ``ordered`` (chunks by their first stamp, messages sorted
        # within a chunk: exact for files written in time order, as every MCAP we write is)
        key = ((lambda c: (c.message_start_time, c.chunk_start_offset)) if ordered
               else (lambda c: c.chunk_start_offset))
        chunks = sorted(self.summary.chunk_indexes, key=key)
        for ci in chunks:
            offsets = ci.message_index_offsets
            if offsets and not any(c in offsets for c in channel_ids):
                continue
            try:
                self.stream.seek(ci.chunk_start_offset + 1 + 8)
                chunk = Chunk.read(ReadDataStream(self.stream))
            except Exception:  # noqa: BLE001 - a damaged chunk index or chunk header
                before = self.dropped_chunks
                self._bad_chunk(ci.chunk_start_offset, ci.message_start_time,
                                ci.message_end_time, "cannot be read")
                if self.dropped_chunks > before:
                    self.dropped_messages += self._count_indexed(ci)
                continue
            before = self.dropped_chunks
            records = self._chunk_messages(chunk, ci.chunk_start_offset, channel_ids)
            if self.dropped_chunks > before:
                self.dropped_messages += self._count_indexed(ci)
            if ordered:
                records.sort(key=lambda r: r[1])
            yield from records

    def verify(self, chunks: bool = True) -> None:
        """Check the data section's CRC and (``chunks``, with a summary) every chunk's."""
        if chunks and self.messages is None:
            for _ in self.iter_raw(set(self.channels)):
                pass
        if self.footer is None or not self.footer.summary_start:
            return
        end = self.footer.summary_start - DATA_END_SIZE
        if end <= len(MAGIC):
            return
        self.stream.seek(end)
        rec = self.stream.read(DATA_END_SIZE)
        if rec[:1] != b"\x0f":  # no DataEnd record just before the summary
            return
        expected = struct.unpack("<I", rec[9:13])[0]
        if expected == 0:
            return
        self.stream.seek(0)
        crc, left = 0, end
        while left > 0:
            block = self.stream.read(min(left, 1 << 22))
            if not block:
                break
            crc = zlib.crc32(block, crc)
            left -= len(block)
        if crc != expected:
            if not self.salvage:
                raise FuzzysegError(f"{self.path}: the MCAP data section fails its CRC check "
                                    "(the file is corrupted); --salvage skips bad chunks")
            self.dropped_ranges.append("data section CRC mismatch")

    def attachment(self, name: str) -> bytes | None:
        if self.messages is not None:
            return self.attachment_data.get(name)
        if name not in (a[0] for a in self.attachments):
            return None
        try:
            for a in self.reader.iter_attachments():
                if a.name == name:
                    return a.data
        except Exception:  # noqa: BLE001
            raise FuzzysegError(f"{self.path}: attachment {name} is damaged") from None
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        if self.messages is not None:
            return dict(self.metadata_records)
        try:
            return {m.name: dict(m.metadata) for m in self.reader.iter_metadata()}
        except Exception:  # noqa: BLE001
            raise FuzzysegError(f"{self.path}: MCAP metadata is damaged") from None

    def close(self) -> None:
        self.stream.close()


FOOTER_BODY = 1 + 8 + 8 + 8 + 4  # bytes: opcode, length, summary start, offset start, CRC
DATA_END_SIZE = 1 + 8 + 4  # bytes: opcode, length, data section CRC


class McapBag(Bag):
    """One MCAP file, or the MCAP files of a rosbag2 folder, decoded with their schemas."""

    def __init__(self, path: Path, files: list[Path], kind: str = "mcap",
                 salvage: bool = False) -> None:
        super().__init__(path)
        self.kind = kind
        self.files: list[McapFile] = []
        try:
            for f in files:
                self.files.append(McapFile(f, salvage))
        except BaseException:
            self.close()
            raise
        definitions: dict[str, str] = {}
        self.encodings: dict[str, str] = {}
        starts, ends = [], []
        for f in self.files:
            for cid, ch in f.channels.items():
                schema = f.schemas.get(ch.schema_id)
                typename = schema.name if schema is not None else ""
                if schema is not None and schema.encoding == "ros2msg":
                    definitions.setdefault(typename, schema.data.decode("utf-8", "replace"))
                elif typename:
                    definitions.setdefault(typename, "")
                self.topics.setdefault(ch.topic, typename)
                self.encodings.setdefault(ch.topic, ch.message_encoding)
                self.counts[ch.topic] = self.counts.get(ch.topic, 0) + f.counts.get(cid, 0)
            if any(f.counts.values()):
                starts.append(f.start_ns)
                ends.append(f.end_ns)
            self.attachments += f.attachments
            self.metadata_names += f.metadata_names
        self.start_ns = min(starts, default=0)
        self.end_ns = max(ends, default=0)
        self.definitions = definitions
        self._definitions = {k: v for k, v in definitions.items() if k}
        self._store: tuple[object, list[str]] | None = None

    def _types(self) -> tuple[object, list[str]]:
        # built on first use: listing a file (`fuzzyseg info`) decodes nothing
        if self._store is None:
            self._store = typestore_from_definitions(self._definitions)
        return self._store

    @property
    def store(self) -> object:
        """The type store of the file's embedded definitions."""
        return self._types()[0]

    @property
    def undecodable(self) -> list[str]:
        """Type names that neither the file nor ROS 2 Humble defines usably."""
        return self._types()[1]

    def read_raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        for topic in topics:
            typename = self.topics[topic]
            if self.encodings[topic] != "cdr":
                raise FuzzysegError(f"{self.path}: topic {topic} is encoded as "
                                    f"{self.encodings[topic]!r}, not ROS 2 CDR")
            if typename in self.undecodable or not typename:
                raise FuzzysegError(f"{self.path}: topic {topic} has type {typename!r}, which "
                                    "has no usable definition in the file")
        for f in self.files:
            ids = {cid for cid, ch in f.channels.items() if ch.topic in topics}
            for cid, log_time, raw in f.iter_raw(ids):
                yield f.channels[cid].topic, log_time, raw

    def read_raw_ordered(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        def one(f: McapFile) -> Iterator[tuple[str, int, bytes]]:
            ids = {cid for cid, ch in f.channels.items() if ch.topic in topics}
            for cid, log_time, raw in f.iter_raw(ids, ordered=True):
                yield f.channels[cid].topic, log_time, raw
        return heapq.merge(*(one(f) for f in self.files), key=lambda m: m[1])

    def definition(self, topic: str) -> str:
        text = self.definitions.get(self.topics[topic], "")
        return text if text.strip() else super().definition(topic)

    def verify(self, chunks: bool = True) -> None:
        for f in self.files:
            f.verify(chunks)

    def dropped(self) -> tuple[int, int, list[str]]:
        """Chunks skipped by --salvage: their number, messages in them (0: unknown, no
        index) and time ranges."""
        return (sum(f.dropped_chunks for f in self.files),
                sum(f.dropped_messages for f in self.files),
                [r for f in self.files for r in f.dropped_ranges])

    def decode(self, raw: bytes, topic: str) -> object:
        typename = self.topics[topic]
        try:
            return self.store.deserialize_cdr(raw, typename)
        except Exception as exc:  # noqa: BLE001 - rosbags SerdeError and friends
            raise FuzzysegError(
                f"{self.path}: cannot decode a {typename} on {topic} ({exc})") from None

    def attachment(self, name: str) -> bytes | None:
        for f in self.files:
            data = f.attachment(name)
            if data is not None:
                return data
        return None

    def metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for f in self.files:
            out.update(f.metadata())
        return out

    def close(self) -> None:
        for f in self.files:
            f.close()


class RosbagsBag(Bag):
    """A rosbag2 sqlite3 bag (folder or ``.db3``), read with ``rosbags``."""

    kind = "rosbag2 (sqlite3)"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        from rosbags.highlevel import AnyReader

        try:
            self.reader = AnyReader([path], default_typestore=typestore())
            self.reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds
            raise FuzzysegError(f"{path}: cannot read ROS 2 bag ({exc})") from None
        for name, info in self.reader.topics.items():
            self.topics[name] = info.msgtype
            self.counts[name] = info.msgcount
        if self.reader.message_count:
            self.start_ns = self.reader.start_time
            self.end_ns = self.reader.end_time - 1  # rosbags: end time is one past the last
        self.store = self.reader.typestore

    def read_raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        try:
            for conn, log_time, raw in self.reader.messages(connections=conns):
                yield conn.topic, log_time, raw
        except Exception as exc:  # noqa: BLE001
            raise FuzzysegError(f"{self.path}: cannot read ROS 2 bag ({exc})") from None

    def decode(self, raw: bytes, topic: str) -> object:
        try:
            return self.reader.deserialize(raw, self.topics[topic])
        except Exception as exc:  # noqa: BLE001
            raise FuzzysegError(
                f"{self.path}: cannot decode a {self.topics[topic]} on {topic} ({exc})") from None

    def close(self) -> None:
        self.reader.close()


def _bag_folder_files(path: Path) -> tuple[str, list[Path], str]:
    meta = read_yaml(path / "metadata.yaml", "rosbag2 metadata")
    try:
        info = meta["rosbag2_bagfile_information"]
        storage = str(info.get("storage_identifier", ""))
        files = [path / f for f in info.get("relative_file_paths", [])]
        compression = str(info.get("compression_mode", "") or "")
    except (KeyError, TypeError, AttributeError) as exc:
        raise FuzzysegError(f"{path}: metadata.yaml is not a rosbag2 description ({exc})") from None
    return storage, files, compression


def open_bag(path: str | Path, salvage: bool = False) -> Bag:
    """Open a log; ``-`` is standard input; ``salvage`` skips MCAP chunks that fail checks."""
    path = Path("/dev/stdin") if str(path) == "-" else Path(path)
    if not path.exists():
        raise FuzzysegError(f"{path}: no such file or folder")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise FuzzysegError(f"{path}: a folder, but not a ROS 2 bag (no metadata.yaml)")
        storage, files, compression = _bag_folder_files(path)
        if storage == "mcap" and not compression and files:
            missing = [f for f in files if not f.is_file()]
            if missing:
                raise FuzzysegError(f"{path}: bag file {missing[0].name} is missing")
            return McapBag(path, files, kind="rosbag2 (mcap)", salvage=salvage)
        return RosbagsBag(path)
    if path.suffix == ".db3":
        return RosbagsBag(path)
    return McapBag(path, [path], salvage=salvage)


def topic_list(bag: Bag) -> str:
    return ", ".join(f"{t} ({bag.topics[t].rsplit('/', 1)[-1]})" for t in sorted(bag.topics))


def check_type(bag: Bag, topic: str, allowed: tuple[str, ...]) -> None:
    if bag.topics[topic] not in allowed:
        raise FuzzysegError(f"{bag.path}: topic {topic} has type {bag.topics[topic]}, "
                            f"expected {' or '.join(allowed)}")
