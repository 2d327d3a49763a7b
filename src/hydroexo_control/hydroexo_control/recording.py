"""Crash-safe recording of ROS 2 messages into a standard rosbag2 bag (MCAP storage, ``rosbags``).

:class:`BagRecorder` takes the CDR bytes that rclpy already has (``serialize_message(msg)`` or a
``raw=True`` subscription) and writes them, unchanged, into ``<bag>/<bag>.mcap`` with the rosbags
MCAP writer; ``close()`` writes the MCAP summary/footer and ``metadata.yaml`` as rosbags always does,
so a cleanly closed bag is exactly what rosbags writes (``ros2 bag info``, Foxglove, PlotJuggler,
``mcap_ros2`` open it). :func:`recover` turns a bag left unclosed by a crash into such a bag.

Crash safety: the design and why
--------------------------------
Measured on rosbags 0.11.9: its MCAP writer keeps the open chunk (up to 1 MiB) in memory and the
file behind an 8 KiB Python buffer, and writes the summary, the footer and ``metadata.yaml`` only in
``close()``. A recorder SIGKILLed after 4 s at 1 kHz left a 0-byte ``.mcap`` and no
``metadata.yaml``: every message was lost and no reader would open the directory.

What this module does instead:

1. *Periodic chunk flush.* A chunk is closed and the file buffer flushed to the kernel as soon as
   its oldest message is ``flush_period`` old (default 0.25 s): on the next :meth:`BagRecorder.write`
   when messages keep coming, or by a small background thread when they stop. Data handed to the
   kernel survives the death of the process (SIGKILL, segfault, ``os._exit``), so a kill loses at
   most the last ~``1.25 * flush_period`` of messages (≈ 0.3 s). The schema and channel records are
   flushed at construction, so even an early kill leaves every topic described.
   (Power loss is a different failure: only ``fsync`` protects against it; not done here.)
2. *Recovery* (:func:`recover`) rewrites an unclosed MCAP from its complete chunks: each chunk
   record is copied byte for byte (a torn last record is dropped), its message indexes are rebuilt
   from the chunk's content, and the summary, footer and ``metadata.yaml`` are written as rosbags
   writes them, into a temporary file that atomically replaces the original. The bag CLI
   (``python -m hydroexo_control.bag``) calls it automatically; a launcher calls it after a crash.
   It is idempotent (a clean bag is left untouched) and refuses to touch a bag whose recorder is
   still alive (the recorder holds an exclusive ``flock`` on its ``.mcap`` while open; the kernel
   drops it when the process dies, however it dies).

Why not the alternatives: splitting into files closed every 0.5 s keeps every file valid but
produces thousands of files per run (PlotJuggler and Foxglove open one file at a time) and still
leaves a torn last file; sqlite3 storage would survive a kill only with a commit per message
(rosbags commits on close) and ``metadata.yaml`` would still be missing. One MCAP file, flushed
chunks and a small deterministic recovery keep the bag standard and the failure window small.

Measured (2-core machine, 1 kHz writes on 2 topics, SIGKILL at a random instant, 16 runs): the
oldest message lost was at most 0.21 s old idle and 0.25 s old with both cores saturated by other
processes; every message the recorder had reported flushed survived. :func:`recover` rewrote a
105 MB, 480 000-message file (60 s of all 8 project topics at 1 kHz) in 0.7 s.

Notes
-----
- rclpy's ``serialize_message`` leaves CDR alignment padding uninitialised (measured: the padding
  bytes differ from call to call), so rosbags' re-serialization of the same message is *not*
  byte-identical; field values are. It also sizes each empty float64 sequence 4 bytes too long
  (an empty ``JointState``: 44 bytes for 36 of content), which rosbags' strict
  ``deserialize_cdr`` rejects; :func:`hydroexo_control.bag.read_bag` tolerates it. The bag stores
  rclpy's bytes verbatim, as rosbag2 does; mcap_ros2, Foxglove and ROS 2 readers decode them.
- Usage from a node: subscribe with ``raw=True`` (the callback gets the CDR ``bytes``, no
  deserialization) and call ``recorder.write(topic, data, node.get_clock().now().nanoseconds)``.
- The recorder relies on three attributes of the rosbags MCAP writer (``storage.chunk``,
  ``storage.close_chunk()``, ``storage.bio``), checked at construction; rosbags is pinned.
"""
from __future__ import annotations

import atexit
import fcntl
import math
import mmap
import operator
import os
import struct
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from io import BytesIO, StringIO
from pathlib import Path

__all__ = [
    "BagRecorder",
    "BagError",
    "NotABagError",
    "BagBusyError",
    "UnclosedBagError",
    "RecoveryReport",
    "recover",
    "needs_recovery",
    "make_typestore",
    "hydroexo_msg_dir",
    "RECORDER_QOS_DEPTH",
]

RECORDER_QOS_DEPTH = 10  # 1 (count): depth of the reliable, volatile QoS the project publishes with

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX = 0x06, 0x07, 0x08
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = (
    0x0B, 0x0C, 0x0D, 0x0E, 0x0F)
_FOOTER_LEN = 1 + 8 + 20 + 8  # op, record length, summary_start + summary_offset_start + crc, magic


class BagError(Exception):
    """A bag cannot be written, read or recovered; the message names the path and the reason."""


class NotABagError(BagError):
    """The path is missing or holds neither ``metadata.yaml`` nor an ``.mcap`` file."""


class BagBusyError(BagError):
    """The bag is still open in a running :class:`BagRecorder` (its ``.mcap`` is ``flock``-ed)."""


class UnclosedBagError(BagError):
    """The bag was not closed cleanly (recorder killed?); :func:`recover` makes it readable."""


# --------------------------------------------------------------------------------------------
# type store
# --------------------------------------------------------------------------------------------

def _store_enum():
    from rosbags.typesys import Stores

    for name in ("ROS2_JAZZY", "ROS2_HUMBLE", "LATEST"):
        if hasattr(Stores, name):
            return getattr(Stores, name)
    raise BagError(f"rosbags has none of the stores ROS2_JAZZY, ROS2_HUMBLE, LATEST: {list(Stores)}")


def hydroexo_msg_dir() -> Path:
    """Directory of the ``hydroexo_msgs`` ``.msg`` files the running rclpy classes were built from.

    Looked up in this order: ``ament_index_python`` (share directory of ``hydroexo_msgs``),
    ``sys.prefix/share/hydroexo_msgs/msg`` (the project venv), then the source tree
    ``src/hydroexo_msgs/msg`` of the repository holding this file.

    Raises
    ------
    BagError
        If none of these holds a ``.msg`` file; the message lists the places tried.
    """
    tried = []
    try:
        from ament_index_python.packages import get_package_share_directory

        tried.append(Path(get_package_share_directory("hydroexo_msgs")) / "msg")
    except Exception:  # noqa: BLE001 - ament index absent or package not registered: use fallbacks
        pass
    tried.append(Path(sys.prefix) / "share" / "hydroexo_msgs" / "msg")
    tried.append(Path(__file__).resolve().parents[2] / "hydroexo_msgs" / "msg")
    for d in tried:
        if d.is_dir() and any(d.glob("*.msg")):
            return d
    raise BagError("no hydroexo_msgs .msg files found; tried " + ", ".join(str(d) for d in tried))


def make_typestore():
    """A rosbags type store with the ROS 2 Jazzy standard types plus every ``hydroexo_msgs`` type.

    Returns
    -------
    rosbags.typesys.store.Typestore
        A new store (stores are mutable; callers may register more types).
    """
    from rosbags.typesys import get_types_from_msg, get_typestore

    ts = get_typestore(_store_enum())
    types = {}
    for f in sorted(hydroexo_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(encoding="utf8"), f"hydroexo_msgs/msg/{f.stem}"))
    ts.register(types)
    return ts


def _recorder_qos():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    return Qos(QosHistory.KEEP_LAST, RECORDER_QOS_DEPTH, QosReliability.RELIABLE, QosDurability.VOLATILE,
               QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


# --------------------------------------------------------------------------------------------
# recorder
# --------------------------------------------------------------------------------------------

class BagRecorder:
    """Record serialized ROS 2 messages into a new rosbag2 bag (MCAP), crash-safe to ~0.3 s.

    Parameters
    ----------
    path : pathlib.Path
        Bag directory to create; it must not exist or be empty. The data go to
        ``path/<path.name>.mcap``, ``metadata.yaml`` is written by :meth:`close`.
    topics : Mapping[str, str]
        Topic name -> ROS type string, e.g. ``{"/hydroexo/valve_command":
        "hydroexo_msgs/msg/ValveCommand"}``. Every type must be a Jazzy standard type or a
        ``hydroexo_msgs`` type (see :func:`make_typestore`).
    flush_period : float, optional
        s, > 0: a chunk is flushed to the kernel once its oldest message is this old
        (default 0.25 s). A SIGKILL loses at most about ``1.25 * flush_period`` of data.

    Raises
    ------
    FileExistsError
        If ``path`` exists and is not an empty directory.
    ValueError
        If ``topics`` is empty, a topic name or type is malformed or unknown, or
        ``flush_period`` is not a positive finite number.

    Notes
    -----
    Thread-safe: :meth:`write` may be called from several executor threads. Use it as a context
    manager or call :meth:`close`; an ``atexit`` hook also closes it at normal interpreter exit.
    After any other exit (SIGKILL, SIGTERM without a handler, a crash) call :func:`recover`.
    """

    def __init__(self, path: Path, topics: Mapping[str, str], *, flush_period: float = 0.25) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        path = Path(path)
        if not topics:
            raise ValueError(f"topics is empty: nothing to record into {path}")
        if not (isinstance(flush_period, (int, float)) and math.isfinite(flush_period) and flush_period > 0):
            raise ValueError(f"flush_period must be a positive number of seconds, got {flush_period!r}")
        typestore = make_typestore()
        for topic, msgtype in topics.items():
            if not isinstance(topic, str) or not topic.startswith("/"):
                raise ValueError(f"topic name must be an absolute name like '/hydroexo/x', got {topic!r}")
            if not isinstance(msgtype, str) or msgtype.count("/") != 2 or "/msg/" not in msgtype:
                raise ValueError(f"type of {topic} must look like 'pkg/msg/Name', got {msgtype!r}")
            if msgtype not in typestore.fielddefs:
                raise ValueError(f"type {msgtype!r} of {topic} is unknown to the type store "
                                 f"(ROS 2 Jazzy standard types + hydroexo_msgs from {hydroexo_msg_dir()})")
        if path.exists():
            if not path.is_dir():
                raise FileExistsError(f"bag path {path} exists and is not a directory")
            if any(path.iterdir()):
                raise FileExistsError(f"bag directory {path} exists and is not empty; "
                                      "record into a new directory (a bag is never appended to)")
            path.rmdir()  # rosbags' Writer creates the directory itself

        self._path = path
        self._flush_period = float(flush_period)
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_custom_data("hydroexo.writer", "hydroexo_control.recording.BagRecorder")
        self._writer.set_custom_data("hydroexo.flush_period_s", f"{self._flush_period:g}")
        self._writer.open()
        storage = self._writer.storage
        if not (hasattr(storage, "chunk") and hasattr(storage, "close_chunk") and hasattr(storage, "bio")):
            self._writer.abort()
            raise BagError("this rosbags version's MCAP writer has no chunk/close_chunk/bio; "
                           "BagRecorder was written against rosbags 0.11 (see requirements/constraints.txt)")
        try:
            fcntl.flock(storage.bio.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self._writer.abort()
            raise BagBusyError(f"cannot lock {storage.path}: {exc}") from exc
        qos = [_recorder_qos()]
        self._connections = {
            topic: self._writer.add_connection(topic, msgtype, typestore=typestore, offered_qos_profiles=qos)
            for topic, msgtype in topics.items()}
        # The rosbags writer put the schema and channel records into the pending chunk: move them
        # to the top level of the data section (valid MCAP) and flush, so a kill before the first
        # chunk still leaves every topic described.
        storage.bio.write(storage.chunk.bio.getvalue())
        storage.chunk.bio = BytesIO()
        storage.bio.flush()

        self._topics = dict(topics)
        self._counts = {t: 0 for t in topics}
        self._flushed = dict(self._counts)
        self._oldest_pending: float | None = None  # monotonic s of the oldest unflushed message
        self._error: BaseException | None = None
        self._closed = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._flush_loop, name=f"BagRecorder flush {path.name}",
                                        daemon=True)
        self._thread.start()
        atexit.register(self.close)

    # -- properties ------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """Bag directory."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag directory."""
        return self._path / f"{self._path.name}.mcap"

    @property
    def topics(self) -> dict[str, str]:
        """Recorded topics, name -> ROS type string."""
        return dict(self._topics)

    @property
    def counts(self) -> dict[str, int]:
        """1 (count): messages accepted by :meth:`write`, per topic."""
        with self._lock:
            return dict(self._counts)

    @property
    def flushed_counts(self) -> dict[str, int]:
        """1 (count): messages handed to the kernel, per topic; these survive a SIGKILL."""
        with self._lock:
            return dict(self._flushed)

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    # -- writing ---------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, t_ns: int) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            One of the topics given at construction.
        data : bytes
            CDR bytes as given by ``rclpy.serialization.serialize_message(msg)`` or a
            ``raw=True`` subscription callback; stored unchanged.
        t_ns : int
            ns, in [0, 2**63): the bag timestamp (MCAP log time). rosbag2 uses the receive time;
            the measurement stamp stays in ``header.stamp`` inside the message.

        Raises
        ------
        KeyError
            If ``topic`` was not declared.
        TypeError
            If ``data`` is not bytes-like or ``t_ns`` is not an integer.
        ValueError
            If ``t_ns`` is out of range.
        BagError
            If the recorder is closed or an earlier background flush failed.
        """
        conn = self._connections.get(topic)
        if conn is None:
            raise KeyError(f"topic {topic!r} is not recorded in {self._path}; "
                           f"recorded: {sorted(self._connections)}")
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f"data for {topic} must be CDR bytes (rclpy.serialization.serialize_message), "
                            f"got {type(data).__name__}")
        t_ns = operator.index(t_ns)
        if not 0 <= t_ns < 2**63:
            raise ValueError(f"t_ns for {topic} must be in [0, 2**63) ns, got {t_ns}")
        with self._lock:
            self._check_usable()
            self._writer.write(conn, t_ns, data)
            self._counts[topic] += 1
            now = time.monotonic()
            if self._oldest_pending is None:
                self._oldest_pending = now
            elif now - self._oldest_pending >= self._flush_period:
                self._flush_locked()

    def flush(self) -> None:
        """Close the pending chunk and hand everything written so far to the kernel."""
        with self._lock:
            self._check_usable()
            self._flush_locked()

    def _check_usable(self) -> None:
        if self._closed:
            raise BagError(f"recorder of {self._path} is closed")
        if self._error is not None:
            raise BagError(f"background flush of {self._path} failed: {self._error!r}") from self._error

    def _flush_locked(self) -> None:
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self._flushed = dict(self._counts)
        self._oldest_pending = None

    def _flush_loop(self) -> None:
        tick = self._flush_period / 4.0
        while not self._stop.wait(tick):
            with self._lock:
                if self._closed or self._error is not None:
                    return
                if (self._oldest_pending is not None
                        and time.monotonic() - self._oldest_pending >= self._flush_period):
                    try:
                        self._flush_locked()
                    except Exception as exc:  # noqa: BLE001 - reported by the next write()/close()
                        self._error = exc
                        return

    # -- closing ---------------------------------------------------------------------------
    def close(self) -> None:
        """Write the remaining chunk, the MCAP summary and ``metadata.yaml``; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
        atexit.unregister(self.close)
        with self._lock:
            self._writer.close()
        if self._error is not None:
            raise BagError(f"background flush of {self._path} failed earlier: {self._error!r}; "
                           "the bag was closed with what could be written") from self._error

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Close normally even on an exception: what was recorded is worth keeping.
        self.close()


# --------------------------------------------------------------------------------------------
# MCAP scanning and recovery
# --------------------------------------------------------------------------------------------

@dataclass
class _Chunk:
    start: int  # byte offset of the chunk record's opcode in the source file
    end: int  # one past its last byte
    t_start: int  # ns
    t_end: int  # ns
    compression: str
    compressed_size: int
    uncompressed_size: int
    index: dict[int, list[tuple[int, int]]]  # channel id -> [(log time ns, offset in chunk records)]


@dataclass
class _Scan:
    header: bytes
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # id -> name, encoding, data
    channels: dict[int, tuple[int, str, str, bytes]] = field(default_factory=dict)  # id -> schema id, topic, enc, md
    chunks: list[_Chunk] = field(default_factory=list)
    good_end: int = 0  # offset after the last record kept
    file_size: int = 0


def _decompress(data: bytes, compression: str) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        if sys.version_info >= (3, 14):
            from compression import zstd
        else:
            from backports import zstd
        return zstd.decompress(data)
    if compression == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _read_str(buf, pos: int) -> tuple[bytes, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos + 4:end]), end


def _parse_schema(body, scan: _Scan) -> None:
    (sid,) = struct.unpack_from("<H", body, 0)
    name, p = _read_str(body, 2)
    enc, p = _read_str(body, p)
    data, p = _read_str(body, p)
    scan.schemas[sid] = (name.decode(), enc.decode(), data)


def _parse_channel(body, scan: _Scan) -> None:
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, p = _read_str(body, 4)
    enc, p = _read_str(body, p)
    (mlen,) = struct.unpack_from("<I", body, p)
    md = bytes(body[p + 4:p + 4 + mlen])
    if len(md) != mlen:
        raise ValueError("channel metadata runs past its record")
    scan.channels[cid] = (sid, topic.decode(), enc.decode(), md)


def _parse_chunk(raw: memoryview, start: int, end: int, scan: _Scan) -> _Chunk:
    """Parse one complete chunk record; ValueError/struct.error if its content is inconsistent."""
    body = raw[start + 9:end]
    t_start, t_end, usize, _crc = struct.unpack_from("<QQQI", body, 0)
    comp, p = _read_str(body, 28)
    (csize,) = struct.unpack_from("<Q", body, p)
    p += 8
    if p + csize != len(body):
        raise ValueError("chunk records do not fill the chunk")
    compression = comp.decode()
    recs = _decompress(bytes(body[p:]), compression) if compression else body[p:]
    if len(recs) != usize:
        raise ValueError("uncompressed size mismatch")
    index: dict[int, list[tuple[int, int]]] = defaultdict(list)
    q = 0
    while q < usize:
        op = recs[q]
        (n,) = struct.unpack_from("<Q", recs, q + 1)
        nxt = q + 9 + n
        if nxt > usize:
            raise ValueError("record runs past the chunk")
        if op == _OP_MESSAGE:
            if n < 22:
                raise ValueError("message record shorter than its fixed fields")
            cid, _seq, log_time = struct.unpack_from("<HIQ", recs, q + 9)
            index[cid].append((log_time, q))
        elif op == _OP_SCHEMA:
            _parse_schema(recs[q + 9:nxt], scan)
        elif op == _OP_CHANNEL:
            _parse_channel(recs[q + 9:nxt], scan)
        q = nxt
    if any(cid not in scan.channels for cid in index):
        raise ValueError("message on an undeclared channel")
    return _Chunk(start, end, t_start, t_end, compression, csize, usize, dict(index))


def _scan_mcap(raw: memoryview) -> _Scan:
    """Keep the longest valid prefix of an MCAP data section: schemas, channels, complete chunks."""
    if bytes(raw[:8]) != _MAGIC or len(raw) < 17 or raw[8] != _OP_HEADER:
        raise ValueError("not an MCAP file (bad magic or header)")
    (hlen,) = struct.unpack_from("<Q", raw, 9)
    pos = 17 + hlen
    if pos > len(raw):
        raise ValueError("MCAP header is truncated")
    scan = _Scan(header=bytes(raw[:pos]), good_end=pos, file_size=len(raw))
    n = len(raw)
    while pos + 9 <= n:
        op = raw[pos]
        (length,) = struct.unpack_from("<Q", raw, pos + 1)
        end = pos + 9 + length
        if end > n:
            break  # torn last record
        if op in (_OP_DATA_END, _OP_FOOTER):
            scan.good_end = n  # end of the data section: what follows is the old summary
            break
        try:
            if op == _OP_CHUNK:
                scan.chunks.append(_parse_chunk(raw, pos, end, scan))
            elif op == _OP_SCHEMA:
                _parse_schema(raw[pos + 9:end], scan)
            elif op == _OP_CHANNEL:
                _parse_channel(raw[pos + 9:end], scan)
            elif op == _OP_MESSAGE:
                raise ValueError("un-chunked message records are not written by BagRecorder")
        except (ValueError, struct.error, IndexError):
            break  # corrupt record: keep what precedes it
        pos = end  # message indexes and other records are skipped: the indexes are rebuilt
        scan.good_end = end
    return scan


def _rec(op: int, body: bytes) -> bytes:
    return bytes((op,)) + struct.pack("<Q", len(body)) + body


def _s(text: str | bytes) -> bytes:
    b = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(b)) + b


def _write_recovered_mcap(dst, scan: _Scan, raw: memoryview, metadata_text: str) -> None:
    """Write header, schemas, channels, the kept chunks with rebuilt indexes, summary and footer."""
    out = BytesIO()
    out.write(scan.header)
    schema_recs = [_rec(_OP_SCHEMA, struct.pack("<H", sid) + _s(name) + _s(enc) + _s(data))
                   for sid, (name, enc, data) in sorted(scan.schemas.items())]
    channel_recs = [_rec(_OP_CHANNEL, struct.pack("<HH", cid, sid) + _s(topic) + _s(enc)
                         + struct.pack("<I", len(md)) + md)
                    for cid, (sid, topic, enc, md) in sorted(scan.channels.items())]
    for r in schema_recs + channel_recs:
        out.write(r)
    dst.write(out.getbuffer())
    pos = out.tell()
    chunk_indexes = []
    stats: dict[int, int] = {cid: 0 for cid in scan.channels}
    for c in scan.chunks:
        chunk_start = pos
        dst.write(raw[c.start:c.end])
        pos += c.end - c.start
        chunk_end = pos
        offsets = []
        idx = BytesIO()
        for cid in sorted(c.index):
            entries = c.index[cid]
            offsets.append((cid, pos + idx.tell()))
            idx.write(_rec(_OP_MESSAGE_INDEX, struct.pack("<HI", cid, 16 * len(entries))
                           + b"".join(struct.pack("<QQ", t, o) for t, o in entries)))
            stats[cid] = stats.get(cid, 0) + len(entries)
        dst.write(idx.getbuffer())
        pos += idx.tell()
        chunk_indexes.append(
            struct.pack("<QQQQ", c.t_start, c.t_end, chunk_start, chunk_end - chunk_start)
            + struct.pack("<I", 10 * len(offsets)) + b"".join(struct.pack("<HQ", k, v) for k, v in offsets)
            + struct.pack("<Q", pos - chunk_end) + _s(c.compression)
            + struct.pack("<QQ", c.compressed_size, c.uncompressed_size))

    times = [t for c in scan.chunks for e in c.index.values() for t, _ in e]
    t_min, t_max = (min(times), max(times)) if times else (0, 0)
    tail = BytesIO()
    metadata_start = pos
    md_map = _s("serialized_metadata") + _s(metadata_text)
    tail.write(_rec(_OP_METADATA, _s("rosbag2") + struct.pack("<I", len(md_map)) + md_map))
    metadata_end = pos + tail.tell()
    tail.write(_rec(_OP_DATA_END, struct.pack("<I", 0)))
    schema_start = pos + tail.tell()
    for r in schema_recs:
        tail.write(r)
    channel_start = pos + tail.tell()
    for r in channel_recs:
        tail.write(r)
    chunk_start = pos + tail.tell()
    for ci in chunk_indexes:
        tail.write(_rec(_OP_CHUNK_INDEX, ci))
    metadata_index_start = pos + tail.tell()
    tail.write(_rec(_OP_METADATA_INDEX, struct.pack("<QQ", metadata_start, metadata_end - metadata_start)
                    + _s("rosbag2")))
    statistics_start = pos + tail.tell()
    tail.write(_rec(_OP_STATISTICS, struct.pack("<QHIIIIQQ", sum(stats.values()), len(scan.schemas),
                                                len(scan.channels), 0, 1, len(scan.chunks), t_min, t_max)
                    + struct.pack("<I", 10 * len(stats))
                    + b"".join(struct.pack("<HQ", k, v) for k, v in sorted(stats.items()))))
    summary_offset_start = pos + tail.tell()
    for op, a, b in ((_OP_SCHEMA, schema_start, channel_start), (_OP_CHANNEL, channel_start, chunk_start),
                     (_OP_CHUNK_INDEX, chunk_start, metadata_index_start),
                     (_OP_METADATA_INDEX, metadata_index_start, statistics_start),
                     (_OP_STATISTICS, statistics_start, summary_offset_start)):
        if b != a:
            tail.write(_rec(_OP_SUMMARY_OFFSET, bytes((op,)) + struct.pack("<QQ", a, b - a)))
    tail.write(_rec(_OP_FOOTER, struct.pack("<QQI", schema_start, summary_offset_start, 0)))
    tail.write(_MAGIC)
    dst.write(tail.getbuffer())


def _has_footer(mcap: Path) -> bool:
    size = mcap.stat().st_size
    if size < 8 + _FOOTER_LEN:
        return False
    with mcap.open("rb") as f:
        f.seek(size - _FOOTER_LEN)
        tail = f.read(_FOOTER_LEN)
    return tail[-8:] == _MAGIC and tail[:9] == bytes((_OP_FOOTER,)) + struct.pack("<Q", 20)


def _mcap_files(path: Path) -> list[Path]:
    meta = path / "metadata.yaml"
    if meta.is_file():
        from ruamel.yaml import YAML

        try:
            info = YAML(typ="safe").load(meta.read_text(encoding="utf8"))["rosbag2_bagfile_information"]
            names = [Path(p).name for p in info["relative_file_paths"]]
        except Exception as exc:  # noqa: BLE001 - any malformed metadata is reported the same way
            raise NotABagError(f"{meta} is not rosbag2 metadata: {exc}") from exc
        if info.get("storage_identifier") != "mcap":
            raise NotABagError(f"{path} uses storage {info.get('storage_identifier')!r}; only mcap is supported")
        files = [path / n for n in names]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise NotABagError(f"{path}: metadata.yaml lists missing files {missing}")
        return files
    return sorted(p for p in path.glob("*.mcap") if p.is_file())


def _check_not_recording(mcap: Path) -> None:
    with mcap.open("rb") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BagBusyError(f"{mcap} is still being recorded by a running BagRecorder (or being "
                               "recovered); close it or stop the recording process first") from None


def needs_recovery(path: Path) -> bool:
    """True if the bag at ``path`` was left unclosed and :func:`recover` must run before reading.

    Parameters
    ----------
    path : pathlib.Path
        Bag directory.

    Raises
    ------
    NotABagError
        If ``path`` is not a directory holding ``metadata.yaml`` or an ``.mcap`` file.
    BagBusyError
        If a live recorder still has the bag open.
    """
    path = Path(path)
    if not path.is_dir():
        raise NotABagError(f"{path} does not exist or is not a directory")
    files = _mcap_files(path)
    if not files:
        raise NotABagError(f"{path} is not a rosbag2 bag: no metadata.yaml and no .mcap file")
    for f in files:
        _check_not_recording(f)
    return not (path / "metadata.yaml").is_file() or not all(_has_footer(f) for f in files)


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` did.

    Attributes: ``path`` (bag directory); ``recovered`` (False: the bag was clean, nothing
    changed); ``counts`` (per-topic messages in the bag afterwards); ``kept_bytes`` (bytes of
    the unclosed file up to its last complete record) and ``dropped_bytes`` (the torn or corrupt
    tail after it, discarded); ``seconds`` (s, wall time taken).
    """

    path: Path
    recovered: bool
    counts: dict[str, int]
    kept_bytes: int
    dropped_bytes: int
    seconds: float

    @property
    def message_count(self) -> int:
        """1 (count): messages in the bag."""
        return sum(self.counts.values())


def _type_hashes(scan: _Scan) -> dict[int, str]:
    """RIHS01 hash per schema id, computed from the schema text stored in the bag ('' if unknown)."""
    from rosbags.typesys import get_types_from_msg, get_typestore

    out = {}
    for sid, (name, enc, data) in scan.schemas.items():
        try:
            if enc != "ros2msg":
                raise ValueError(enc)
            from rosbags.typesys import Stores

            ts = get_typestore(Stores.EMPTY)  # the schema text carries every dependency
            ts.register(get_types_from_msg(data.decode(), name))
            out[sid] = ts.hash_rihs01(name)
        except Exception:  # noqa: BLE001 - the hash is informative only; readers accept ''
            out[sid] = ""
    return out


def _metadata(scan: _Scan, file_name: str, counts_by_cid: dict[int, int], t_min: int, t_max: int) -> dict:
    from ruamel.yaml import YAML

    hashes = _type_hashes(scan)
    topics = []
    for cid, (sid, topic, enc, md) in sorted(scan.channels.items()):
        qos = []
        try:  # channel metadata: string map {"offered_qos_profiles": yaml}
            p, entries = 0, {}
            while p < len(md):
                k, p = _read_str(md, p)
                v, p = _read_str(md, p)
                entries[k.decode()] = v.decode()
            qos = YAML(typ="safe").load(entries.get("offered_qos_profiles", "")) or []
        except Exception:  # noqa: BLE001 - QoS is informative; an unreadable one is left empty
            qos = []
        topics.append({
            "topic_metadata": {"name": topic, "type": scan.schemas[sid][0] if sid in scan.schemas else "",
                               "serialization_format": enc, "offered_qos_profiles": qos,
                               "type_description_hash": hashes.get(sid, "")},
            "message_count": counts_by_cid.get(cid, 0)})
    count = sum(counts_by_cid.values())
    start, duration = (t_min, t_max - t_min) if count else (0, 0)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": {"hydroexo.recovered": "true"},
        "ros_distro": "rosbags",
    }


def _dump_yaml(obj) -> str:
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    s = StringIO()
    yaml.dump(obj, s)
    return s.getvalue()


def recover(path: Path) -> RecoveryReport:
    """Make a bag left unclosed by a crash readable again; a clean bag is left untouched.

    The ``.mcap`` is rewritten from its schemas, channels and complete chunks (copied byte for
    byte; a torn last record is dropped), with rebuilt message indexes, summary and footer, into
    a temporary file that atomically replaces it; then ``metadata.yaml`` is written (marked
    ``custom_data: hydroexo.recovered: 'true'``).

    Parameters
    ----------
    path : pathlib.Path
        Bag directory written by :class:`BagRecorder` (or any single-file rosbags MCAP bag).

    Returns
    -------
    RecoveryReport
        ``recovered`` is False if the bag was already clean.

    Raises
    ------
    NotABagError
        If ``path`` is not a bag, or its ``.mcap`` is not an MCAP file.
    BagBusyError
        If a live recorder still has the bag open.
    BagError
        If the bag has several ``.mcap`` files and no ``metadata.yaml`` (not written by this module).
    """
    t0 = time.perf_counter()
    path = Path(path)
    if not needs_recovery(path):
        counts = {}
        from rosbags.rosbag2 import Reader

        with Reader(path) as reader:
            for c in reader.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return RecoveryReport(path, False, counts, 0, 0, time.perf_counter() - t0)
    files = _mcap_files(path)
    if len(files) != 1:
        raise BagError(f"{path}: cannot recover a bag of {len(files)} .mcap files without metadata.yaml: "
                       f"{[f.name for f in files]}")
    mcap = files[0]
    tmp = mcap.with_name(mcap.name + ".recovering")
    with mcap.open("rb") as src:
        try:
            fcntl.flock(src.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BagBusyError(f"{mcap} is being recorded or recovered by another process") from None
        if os.fstat(src.fileno()).st_size == 0:
            raise NotABagError(f"{mcap} is empty: the recorder died before writing anything")
        mm = mmap.mmap(src.fileno(), 0, access=mmap.ACCESS_READ)  # file-backed: no copy in memory
        raw = memoryview(mm)
        try:
            scan = _scan_mcap(raw)
        except ValueError as exc:
            raise NotABagError(f"{mcap} cannot be recovered: {exc}") from exc
        counts_by_cid: dict[int, int] = defaultdict(int)
        for c in scan.chunks:
            for cid, e in c.index.items():
                counts_by_cid[cid] += len(e)
        times = [t for c in scan.chunks for e in c.index.values() for t, _ in e]
        t_min, t_max = (min(times), max(times)) if times else (0, 0)
        info = _metadata(scan, mcap.name, counts_by_cid, t_min, t_max)
        with tmp.open("wb") as dst:
            _write_recovered_mcap(dst, scan, raw, _dump_yaml(info).strip())
            dst.flush()
            os.fsync(dst.fileno())
        try:
            raw.release()
            mm.close()
        except BufferError:  # a view is still referenced somewhere: the GC closes the map
            pass
        os.replace(tmp, mcap)
        meta_tmp = path / "metadata.yaml.tmp"
        meta_tmp.write_text(_dump_yaml({"rosbag2_bagfile_information": info}), encoding="utf8")
        os.replace(meta_tmp, path / "metadata.yaml")
    counts = {topic: 0 for (_, topic, _, _) in scan.channels.values()}
    for cid, n in counts_by_cid.items():
        counts[scan.channels[cid][1]] += n
    return RecoveryReport(path, True, counts, scan.good_end, scan.file_size - scan.good_end,
                          time.perf_counter() - t0)
