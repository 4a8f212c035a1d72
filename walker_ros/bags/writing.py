"""Writing bags from serialized CDR bytes, as they came off the wire (the recorder's job)."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from walker_ros.bags.common import BagError, typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
COMPRESSIONS = ("none", "zstd")
# metadata.yaml's custom_data[LOG_TIME_KEY] says what the messages' log times are: when the
# recorder received them (rosbag2's default), or the sim time they carry (use_sim_time).
LOG_TIME_KEY = "log_time"
RECEIVE_TIME, SIM_TIME = "receive_time", "sim_time"
LOG_TIMES = (RECEIVE_TIME, SIM_TIME)
STAMP_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")
ROS_DISTRO = "jazzy"  # the distro whose message definitions every bag holds (typestore())


def starts_with_stamp(msgtype: str) -> bool:
    """Whether a Jazzy message type starts with its time: a Header, or a Time (Clock)."""
    definition = typestore().fielddefs.get(msgtype)
    return bool(definition and definition[1]) and definition[1][0][1][1] in STAMP_TYPES


class BagWriter:
    """One rosbag2 folder being written from serialized CDR bytes, as they came off the wire.

    Messages are batched and appended to the storage in one go (MCAP: straight into the open
    chunk, the records rosbags' own writer makes; sqlite3: one `executemany`), which costs a
    third of rosbags' per-message path; the recorder runs in the lockstep loop's process.
    `flush()` hands everything written so far to the file (MCAP: closes the chunk; sqlite3:
    commits), so a killed recorder loses only what came after the last flush, and `reindex()`
    rebuilds the metadata. `close()` writes the index and `metadata.yaml`.
    """

    BATCH = 256  # messages held before they go to the storage
    CHUNK_SIZE = 2**20  # bytes: rosbags' MCAP chunk size

    def __init__(
        self,
        path: str | Path,
        storage: str = "mcap",
        compression: str = "none",
        log_time: str = RECEIVE_TIME,
    ):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"storage must be one of {tuple(STORAGES)}, got {storage!r}")
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if log_time not in LOG_TIMES:
            raise BagError(f"log_time must be one of {LOG_TIMES}, got {log_time!r}")
        if self.path.exists():
            raise BagError(f"{self.path} exists already; bags are never overwritten")
        self.storage, self.compression, self.log_time = storage, compression, log_time
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        self._writer.set_custom_data(LOG_TIME_KEY, log_time)
        if compression == "zstd":
            # MCAP compresses whole chunks (what rosbag2's mcap presets do); sqlite3 can only
            # compress per message (rosbag2's `--compression-mode message`).
            mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
            self._writer.set_compression(mode, CompressionFormat.ZSTD)
        self._pending: list[tuple[int, int, bytes]] = []
        self._connections: dict[int, Connection] = {}
        self.bytes_written = 0  # message data handed to the storage
        self._stored = 0
        self.first_ns: int | None = None
        self.closed = False

    def open(self) -> BagWriter:
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f"cannot create bag {self.path}: {err}") from None
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> Connection:
        """A connection for `topic`; `qos` are the publishers' offered profiles (what
        `ros2 bag play` offers again)."""
        if msgtype not in typestore().fielddefs:
            raise BagError(f"type {msgtype} of {topic} is not a ROS 2 Jazzy message type")
        connection = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=list(qos)
        )
        self._connections[connection.id] = connection
        return connection

    def add_connection(self, **kwargs) -> Connection:
        """rosbags' `Writer.add_connection`, for types outside the Jazzy typestore."""
        connection = self._writer.add_connection(**kwargs)
        self._connections[connection.id] = connection
        return connection

    @property
    def messages(self) -> int:
        return self._stored + len(self._pending)

    def write(self, connection: Connection, t_ns: int, data: bytes) -> None:
        pending = self._pending
        pending.append((connection.id, t_ns, data))
        if len(pending) >= self.BATCH:
            self._drain()

    def _drain(self) -> None:
        items, self._pending = self._pending, []
        if not items:
            return
        if self.first_ns is None:
            self.first_ns = items[0][1]
        self._stored += len(items)
        self.bytes_written += sum(len(data) for _, _, data in items)
        writer = self._writer
        storage = writer.storage
        if isinstance(storage, McapWriter):
            _append_mcap(storage, items, self.CHUNK_SIZE)
        elif isinstance(storage, Sqlite3Writer) and writer.compression_mode == CompressionMode.NONE:
            storage.cursor.executemany(
                "INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)", items
            )
        else:  # sqlite3 with per-message compression: rosbags' own path
            for cid, t, data in items:
                writer.write(self._connections[cid], t, data)
            return
        counts = writer.counts
        for cid, _, _ in items:
            counts[cid] += 1
        writer.min_timestamp = min(writer.min_timestamp, min(t for _, t, _ in items))
        writer.max_timestamp = max(writer.max_timestamp, max(t for _, t, _ in items))

    def flush(self) -> None:
        if self.closed:
            return
        self._drain()
        storage = self._writer.storage
        if isinstance(storage, McapWriter):
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
        elif isinstance(storage, Sqlite3Writer):
            storage.conn.commit()

    def close(self) -> None:
        if not self.closed and self._writer.storage is not None:
            self._drain()
            self._writer.close()
            self._name_the_distro()
        self.closed = True

    def _name_the_distro(self) -> None:
        """metadata.yaml names the distro, as rosbag2 writes it (rosbags writes its own name
        there; the copy inside the storage file keeps that)."""
        metadata = self.path / "metadata.yaml"
        text = metadata.read_text()
        named = text.replace("  ros_distro: rosbags\n", f"  ros_distro: {ROS_DISTRO}\n", 1)
        if named != text:
            tmp = metadata.with_name("metadata.yaml.tmp")
            tmp.write_text(named)
            tmp.replace(metadata)


_MCAP_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log/publish time


def _append_mcap(storage: McapWriter, items: list[tuple[int, int, bytes]], chunk_size: int):
    """`McapWriter.write` for a batch: the same message records and chunk index entries."""
    chunk = storage.chunk
    bio, index = chunk.bio, chunk.msgs
    stats = storage.channel_stats
    for cid, t, data in items:
        if t < chunk.message_start_time:
            chunk.message_start_time = t
        if t > chunk.message_end_time:
            chunk.message_end_time = t
        index[cid].append((t, bio.tell()))
        bio.write(_MCAP_MESSAGE.pack(0x05, 22 + len(data), cid, 0, t, t))
        bio.write(data)
        stats[cid] += 1
        if bio.tell() > chunk_size:
            storage.close_chunk()
            chunk = storage.chunk
            bio, index = chunk.bio, chunk.msgs
    storage.message_start_time = min(storage.message_start_time, min(t for _, t, _ in items))
    storage.message_end_time = max(storage.message_end_time, max(t for _, t, _ in items))


class SplitWriter:
    """A bag that rolls over to `<path>_1`, `<path>_2`, ... after `split_duration_ns` of
    messages (by their log times) or `split_size` bytes of message data (0: no limit). Each
    split is a complete bag of its own, so a killed recorder loses at most (the unflushed end
    of) the last one."""

    def __init__(
        self,
        path: str | Path,
        storage: str = "mcap",
        compression: str = "none",
        split_duration_ns: int = 0,
        split_size: int = 0,
        log_time: str = RECEIVE_TIME,
    ):
        if split_duration_ns < 0 or split_size < 0:
            raise BagError("split_duration and split_size must be >= 0 (0: no splitting)")
        self.base = Path(path)
        self.storage, self.compression, self.log_time = storage, compression, log_time
        self.split_duration_ns, self.split_size = split_duration_ns, split_size
        self.topics: dict[str, tuple[str, list[Qos]]] = {}
        self.paths: list[Path] = []
        self._bag = BagWriter(self.base, storage, compression, log_time).open()
        self.paths.append(self.base)
        self._connections: dict[str, Connection] = {}
        self._split_bytes, self._split_first = 0, None
        self._done_messages = 0
        if not (split_duration_ns or split_size):
            self.write = self._write  # no limits to check: the recorder's hot path

    @property
    def path(self) -> Path:
        """The bag being written now."""
        return self._bag.path

    @property
    def messages(self) -> int:
        """Messages written to every split so far."""
        return self._done_messages + self._bag.messages

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        self._connections[topic] = self._bag.add_topic(topic, msgtype, qos)
        self.topics[topic] = (msgtype, list(qos))

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        self._bag.write(self._connections[topic], t_ns, data)

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Write one message to the current split, first rolling over if it is full."""
        if self._split_first is None:
            self._split_first = t_ns
        elif (self.split_size and self._split_bytes + len(data) > self.split_size) or (
            self.split_duration_ns and t_ns - self._split_first >= self.split_duration_ns
        ):
            self.roll()
            self._split_first = t_ns
        self._split_bytes += len(data)
        self._bag.write(self._connections[topic], t_ns, data)

    def roll(self) -> Path:
        """Close the current split and start the next one (same topics and QoS)."""
        self._bag.close()
        self._done_messages += self._bag.messages
        self._split_bytes = 0
        n = len(self.paths)
        while Path(f"{self.base}_{n}").exists():  # never overwrite: take the next free name
            n += 1
        self._bag = BagWriter(
            f"{self.base}_{n}", self.storage, self.compression, self.log_time
        ).open()
        self.paths.append(self._bag.path)
        self._connections = {
            topic: self._bag.add_topic(topic, msgtype, qos)
            for topic, (msgtype, qos) in self.topics.items()
        }
        return self._bag.path

    def flush(self) -> None:
        self._bag.flush()

    def close(self) -> None:
        self._bag.close()
