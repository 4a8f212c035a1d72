"""Walker recordings as rosbag2 folders: write, inspect, export, plot, render and repair them.

Built on rosbags, so every tool here works without a ROS graph; the recorder node
(`walker_ros/nodes/recorder.py`) is a thin adapter over `SplitWriter`. rclpy (through the
contract) is imported only by the functions that rebuild observations, never at import time.

Bags are rosbag2 version 9 folders (`metadata.yaml` plus one `.mcap` or `.db3` file) that
`ros2 bag info` and `ros2 bag play` read. A bag is never overwritten.
"""

from __future__ import annotations

import sqlite3
import struct
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from itertools import pairwise
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML, YAMLError

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
COMPRESSIONS = ("none", "zstd")
SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}
STEP_NS = 20_000_000  # one physics step of the sim: contract.stamp() advances by this
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"  # a CDR message starts with 00 0x 00 00, never with this
OUTCOME_TERMINATES = {"fell": (True, False), "finished": (True, False), "time_limit": (False, True)}


class BagError(Exception):
    """A bag the user pointed at cannot be used (missing, exists already, not a walker bag)."""


@cache
def typestore():
    """The Jazzy message definitions: what the recorder writes into every bag."""
    return get_typestore(Stores.ROS2_JAZZY)


# Writing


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

    def __init__(self, path: str | Path, storage: str = "mcap", compression: str = "none"):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"storage must be one of {tuple(STORAGES)}, got {storage!r}")
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if self.path.exists():
            raise BagError(f"{self.path} exists already; bags are never overwritten")
        self.storage, self.compression = storage, compression
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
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
        self.closed = True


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
    messages or `split_size` bytes of message data (0: no limit). Each split is a complete bag
    of its own, so a killed recorder loses at most (the unflushed end of) the last one."""

    def __init__(
        self,
        path: str | Path,
        storage: str = "mcap",
        compression: str = "none",
        split_duration_ns: int = 0,
        split_size: int = 0,
    ):
        if split_duration_ns < 0 or split_size < 0:
            raise BagError("split_duration and split_size must be >= 0 (0: no splitting)")
        self.base = Path(path)
        self.storage, self.compression = storage, compression
        self.split_duration_ns, self.split_size = split_duration_ns, split_size
        self.topics: dict[str, tuple[str, list[Qos]]] = {}
        self.paths: list[Path] = []
        self._bag = BagWriter(self.base, storage, compression).open()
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
        self._bag = BagWriter(f"{self.base}_{n}", self.storage, self.compression).open()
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


# Reading


def _bag_dir(path: str | Path) -> Path:
    bag = Path(path)
    if not bag.exists():
        raise BagError(f"no bag at {bag}")
    if not bag.is_dir():
        raise BagError(f"{bag} is not a rosbag2 folder (give the folder, not a file in it)")
    if not (bag / "metadata.yaml").is_file():
        raise BagError(
            f"{bag} has no metadata.yaml (a recording that was killed?): "
            f"run `walker-ros bag reindex {bag}`"
        )
    return bag


def _metadata(bag: Path) -> dict[str, Any]:
    try:
        return YAML(typ="safe").load((bag / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"
        ]
    except (OSError, YAMLError, KeyError, TypeError) as err:
        raise BagError(f"unreadable metadata.yaml in {bag}: {err}") from None


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    count: int
    serialization_format: str


@dataclass(frozen=True)
class BagInfo:
    """What `ros2 bag info` reports, from `metadata.yaml` and the files' sizes."""

    path: Path
    files: tuple[str, ...]
    size: int
    storage_id: str
    ros_distro: str
    duration_ns: int
    start_ns: int
    messages: int
    topics: tuple[TopicInfo, ...]
    compression: str = ""

    @property
    def end_ns(self) -> int:
        return self.start_ns + self.duration_ns

    def count(self, topic: str) -> int:
        return next((t.count for t in self.topics if t.name == topic), 0)


def info(path: str | Path) -> BagInfo:
    bag = _bag_dir(path)
    meta = _metadata(bag)
    try:
        files = tuple(str(f) for f in meta["relative_file_paths"])
        topics = tuple(
            sorted(
                (
                    TopicInfo(
                        t["topic_metadata"]["name"],
                        t["topic_metadata"]["type"],
                        int(t["message_count"]),
                        t["topic_metadata"]["serialization_format"],
                    )
                    for t in meta["topics_with_message_count"]
                ),
                key=lambda t: t.name,
            )
        )
        return BagInfo(
            path=bag,
            files=files,
            size=sum((bag / Path(f).name).stat().st_size for f in files),
            storage_id=meta["storage_identifier"],
            ros_distro=meta.get("ros_distro") or "unknown",
            duration_ns=int(meta["duration"]["nanoseconds"]),
            start_ns=int(meta["starting_time"]["nanoseconds_since_epoch"]),
            messages=int(meta["message_count"]),
            topics=topics,
            compression=meta.get("compression_format") or "",
        )
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(f"invalid metadata.yaml in {bag}: missing or bad {err}") from None
    except OSError as err:
        raise BagError(f"bag {bag} is missing a file: {err}") from None


def _format_size(size: int) -> str:
    value, units = float(size), ("B", "KiB", "MiB", "GiB", "TiB")
    index = 0
    while value >= 1024 and index < len(units) - 1:
        value /= 1024
        index += 1
    return f"{value:.0f} {units[index]}" if index == 0 else f"{value:.1f} {units[index]}"


def _format_time(ns: int) -> str:
    sec, frac = divmod(ns, 1_000_000_000)
    local = time.localtime(sec)
    day = f"{local.tm_mday:2d}"  # strftime's %e
    return (
        f"{time.strftime('%b', local)} {day} {time.strftime('%Y %H:%M:%S', local)}"
        f".{frac:09d} ({sec}.{frac:09d})"
    )


def format_info(bag: BagInfo) -> str:
    """The text `ros2 bag info` prints for this bag (Jazzy's layout, labels in 19 columns)."""
    pad = " " * 19
    sec, frac = divmod(bag.duration_ns, 1_000_000_000)
    lines = [
        "",
        f"{'Files:':<19}{bag.files[0] if bag.files else ''}",
        *(pad + f for f in bag.files[1:]),
        f"{'Bag size:':<19}{_format_size(bag.size)}",
        f"{'Storage id:':<19}{bag.storage_id}",
        f"{'ROS Distro:':<19}{bag.ros_distro}",
        f"{'Duration:':<19}{sec}.{frac:09d}s",
        f"{'Start:':<19}{_format_time(bag.start_ns)}",
        f"{'End:':<19}{_format_time(bag.end_ns)}",
        f"{'Messages:':<19}{bag.messages}",
    ]
    topics = [
        f"Topic: {t.name} | Type: {t.type} | Count: {t.count} | "
        f"Serialization Format: {t.serialization_format}"
        for t in bag.topics
    ]
    lines.append("Topic information: " + (topics[0] if topics else ""))
    lines += [pad + t for t in topics[1:]]
    lines += [f"{'Service:':<19}0", "Service information: "]
    return "\n".join(lines) + "\n"


class _Reader:
    """AnyReader over one bag, with the walker's topics found by their contract names."""

    def __init__(self, path: str | Path, namespace: str | None = None):
        from rosbags.highlevel import AnyReader, AnyReaderError

        self.bag = _bag_dir(path)
        self.reader = AnyReader([self.bag], default_typestore=typestore())
        try:
            self.reader.open()
        except (AnyReaderError, OSError) as err:
            raise BagError(f"cannot read bag {self.bag}: {err}") from None
        self.namespace = _pick_namespace(self.reader.connections, namespace, self.bag)

    def topic(self, relative: str) -> str:
        return relative if relative.startswith("/") else f"{self.namespace}/{relative}"

    def messages(self, relatives: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(contract name, bag time, message) in bag order (the order the recorder got them)."""
        wanted = {self.topic(r): r for r in relatives}
        connections = [c for c in self.reader.connections if c.topic in wanted]
        deserialize = self.reader.deserialize
        for connection, t, raw in self.reader.messages(connections=connections):
            yield wanted[connection.topic], t, deserialize(raw, connection.msgtype)

    def close(self) -> None:
        self.reader.close()

    def __enter__(self) -> _Reader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _pick_namespace(connections: Sequence[Connection], wanted: str | None, bag: Path) -> str:
    """The namespace of the walker in the bag: the prefix before `/joint_states`."""
    suffix = "/joint_states"  # contract.JOINT_STATES, without importing rclpy
    found = sorted({c.topic[: -len(suffix)] for c in connections if c.topic.endswith(suffix)})
    if wanted is not None:
        wanted = "/" + wanted.strip("/") if wanted.strip("/") else ""
        if wanted not in found:
            raise BagError(f"no walker in namespace {wanted or '/'!r} in {bag} (found {found})")
        return wanted
    if not found:
        raise BagError(f"{bag} holds no walker topics (no .../joint_states)")
    if len(found) > 1:
        names = ", ".join(ns or "/" for ns in found)
        raise BagError(f"{bag} holds several walkers ({names}): choose one with --namespace")
    return found[0]


# Episodes


@dataclass(frozen=True)
class EpisodeRow:
    index: int
    seed: int
    steps: int
    episode_return: float
    outcome: str
    end_ns: int  # header stamp of the episode's last step

    @property
    def start_ns(self) -> int:
        """Stamp of the episode's reset observation."""
        return self.end_ns - self.steps * STEP_NS


@dataclass(frozen=True)
class EpisodeReport:
    namespace: str
    rows: tuple[EpisodeRow, ...]

    @property
    def returns(self) -> np.ndarray:
        return np.array([r.episode_return for r in self.rows], dtype=np.float64)

    @property
    def outcomes(self) -> Counter:
        return Counter(r.outcome for r in self.rows)

    @property
    def steps(self) -> int:
        return sum(r.steps for r in self.rows)


def episodes(path: str | Path, namespace: str | None = None) -> EpisodeReport:
    """One row per `episode` message (decoded like `contract.episode_summary`)."""
    from walker_ros import contract

    rows = []
    with _Reader(path, namespace) as reader:
        for _, _, msg in reader.messages([contract.EPISODE]):
            summary = contract.episode_summary(msg)
            rows.append(
                EpisodeRow(
                    summary.index,
                    summary.seed,
                    summary.steps,
                    summary.episode_return,
                    summary.outcome,
                    contract.stamp_ns(msg.header.stamp),
                )
            )
        return EpisodeReport(reader.namespace, tuple(rows))


def format_episodes(report: EpisodeReport) -> str:
    lines = [f"{'episode':>7} {'seed':>6} {'steps':>6} {'return':>10}  outcome"]
    lines += [
        f"{r.index:>7} {r.seed:>6} {r.steps:>6} {r.episode_return:>10.2f}  {r.outcome}"
        for r in report.rows
    ]
    if report.rows:
        returns = report.returns
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(report.outcomes.items()))
        lines.append(
            f"{len(report.rows)} episodes, {report.steps} steps: return mean "
            f"{returns.mean():.2f}, std {returns.std():.2f}, min {returns.min():.2f}, "
            f"max {returns.max():.2f}; {outcomes}"
        )
    else:
        lines.append("0 episodes")
    return "\n".join(lines) + "\n"


# Export


@dataclass
class Transitions:
    """(obs, action, reward, next_obs, terminated, truncated) as the env saw them; `stamp` is
    next_obs's header stamp. `skipped` counts steps that could not be rebuilt (a message
    missing from the bag, no command seen yet)."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    stamp: np.ndarray
    skipped: int = 0
    ARRAYS: ClassVar[tuple[str, ...]] = (
        "obs",
        "action",
        "reward",
        "next_obs",
        "terminated",
        "truncated",
        "stamp",
    )

    def __len__(self) -> int:
        return len(self.reward)

    def save(self, out: str | Path) -> None:
        np.savez(out, **{name: getattr(self, name) for name in self.ARRAYS})


MODES = ("lockstep", "realtime")


@dataclass
class _Observation:
    stamp: int
    obs: np.ndarray
    position: int  # in bag order
    latest: np.ndarray | None  # the last command before it (what realtime mode holds)
    reward: float | None = None  # None: a reset observation (or the first in the bag)
    answer: np.ndarray | None = None  # lockstep: the first command after it


def transitions(
    path: str | Path, namespace: str | None = None, mode: str = "lockstep"
) -> Transitions:
    """Rebuild the env's transitions from the sensor, command, reward and episode topics.

    Sensors pair by header stamp (the first complete set wins: lockstep resends repeat a
    stamp). In bag order a reward belongs to the observation just before it; an observation
    with no reward is a reset observation, which ends no transition. The `episode` message at
    a stamp ends the episode there: fell/finished -> terminated, time_limit -> truncated,
    reset -> neither.

    Actions, `mode` lockstep: every observation is answered by one command, the first after it
    in bag order, and that command drives the step from it (the answer to an episode's last
    observation starts the next episode instead). `mode` realtime: the sim holds the last command,
    so the action is the latest command before the observation (its command timeout, zero
    effort after silence, is not in the bag).
    """
    from walker_ros import contract

    if mode not in MODES:
        raise BagError(f"mode must be one of {MODES}, got {mode!r}")
    fields = ("joint_states", "imu", "twist", "scan", "contact_1", "contact_2")
    sensors = dict(
        zip(
            (
                contract.JOINT_STATES,
                contract.IMU,
                contract.TWIST,
                contract.SCAN,
                *contract.CONTACTS,
            ),
            fields,
        )
    )
    pending: dict[int, dict[str, Any]] = {}
    observations: list[_Observation] = []
    ends: dict[int, str] = {}
    last_done, latest = -1, None
    topics = [*sensors, contract.COMMANDS, contract.REWARD, contract.EPISODE]
    with _Reader(path, namespace) as reader:
        for position, (topic, _, msg) in enumerate(reader.messages(topics)):
            if topic in sensors:
                t = contract.stamp_ns(msg.header.stamp)
                if t <= last_done:
                    continue  # a resend of an observation we have
                slots = pending.setdefault(t, {})
                slots[sensors[topic]] = msg
                if len(slots) == len(fields):
                    for old in [k for k in pending if k <= t]:
                        del pending[old]
                    msgs = contract.SensorMessages(
                        *(slots[f] for f in fields[:4]), (slots["contact_1"], slots["contact_2"])
                    )
                    obs = contract.to_observation(msgs)
                    observations.append(_Observation(t, obs, position, latest))
                    last_done = t
            elif topic == contract.COMMANDS:
                try:
                    action = contract.effort_to_action(msg.data)[0]
                except contract.CommandError:
                    continue  # the sim rejected it too
                latest = action
                if observations and observations[-1].answer is None:
                    observations[-1].answer = action
            elif topic == contract.REWARD:
                if observations and observations[-1].reward is None:
                    observations[-1].reward = float(msg.data)
            else:
                ends[contract.stamp_ns(msg.header.stamp)] = contract.episode_summary(msg).outcome

    rows, skipped = [], 0
    for before, after in pairwise(observations):
        if after.reward is None:
            continue  # a reset: no transition leads to it
        action = before.answer if mode == "lockstep" else after.latest
        if after.stamp - before.stamp != STEP_NS or action is None:
            skipped += 1
            continue
        terminated, truncated = OUTCOME_TERMINATES.get(ends.get(after.stamp, ""), (False, False))
        rows.append(
            (before.obs, action, after.reward, after.obs, terminated, truncated, after.stamp)
        )
    n = len(rows)
    columns = list(zip(*rows)) if rows else [[]] * 7
    return Transitions(
        obs=np.array(columns[0], dtype=np.float32).reshape(n, contract.OBS_DIM),
        action=np.array(columns[1], dtype=np.float32).reshape(n, contract.ACT_DIM),
        reward=np.array(columns[2], dtype=np.float64),
        next_obs=np.array(columns[3], dtype=np.float32).reshape(n, contract.OBS_DIM),
        terminated=np.array(columns[4], dtype=bool),
        truncated=np.array(columns[5], dtype=bool),
        stamp=np.array(columns[6], dtype=np.int64),
        skipped=skipped,
    )


def with_suffix(out: str | Path, suffix: str) -> Path:
    """`out`, with `suffix` appended unless it ends in it already (what the verbs write to)."""
    target = Path(out)
    return target if target.suffix == suffix else target.with_name(target.name + suffix)


def _new_file(out: str | Path, suffix: str, overwrite: bool) -> Path:
    target = with_suffix(out, suffix)
    if target.exists() and not overwrite:
        raise BagError(f"{target} exists already (pass --overwrite to replace it)")
    if not target.parent.is_dir():
        raise BagError(f"folder {target.parent} does not exist")
    return target


def export(
    path: str | Path,
    out_npz: str | Path,
    namespace: str | None = None,
    mode: str = "lockstep",
    overwrite: bool = False,
) -> tuple[Path, Transitions]:
    """Save `transitions(path)` with np.savez (plain arrays, loadable without pickle)."""
    target = _new_file(out_npz, ".npz", overwrite)
    result = transitions(path, namespace, mode)
    result.save(target)
    return target, result


# Plot


def plot(
    path: str | Path,
    out_png: str | Path,
    episode: int | None = None,
    namespace: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Returns per episode, and the joint angles over one episode (default: the last one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from walker_ros import contract

    target = _new_file(out_png, ".png", overwrite)
    report = episodes(path, namespace)
    if not report.rows:
        raise BagError(f"{path} holds no finished episode to plot")
    if episode is None:
        row = report.rows[-1]
    else:
        row = next((r for r in report.rows if r.index == episode), None)
        if row is None:
            indexes = [r.index for r in report.rows]
            raise BagError(f"no episode {episode} in {path} (episodes: {indexes})")
    stamps, positions = [], []
    with _Reader(path, report.namespace) as reader:
        for _, _, msg in reader.messages([contract.JOINT_STATES]):
            t = contract.stamp_ns(msg.header.stamp)
            if row.start_ns <= t <= row.end_ns and (not stamps or t > stamps[-1]):
                by_name = dict(zip(msg.name, msg.position))
                stamps.append(t)
                positions.append([by_name[n] for n in contract.JOINT_NAMES])

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), constrained_layout=True)
    colors = {"fell": "tab:red", "finished": "tab:green", "time_limit": "tab:blue"}
    top.plot([r.index for r in report.rows], report.returns, color="0.6", lw=1)
    for outcome in sorted(report.outcomes):
        picked = [r for r in report.rows if r.outcome == outcome]
        top.scatter(
            [r.index for r in picked],
            [r.episode_return for r in picked],
            label=outcome,
            color=colors.get(outcome, "tab:gray"),
            zorder=3,
        )
    top.set(xlabel="episode", ylabel="return", title=f"Returns ({report.namespace or '/'})")
    top.xaxis.set_major_locator(MaxNLocator(integer=True))
    top.legend()
    seconds = (np.array(stamps, dtype=np.int64) - row.start_ns) / 1e9
    angles = np.array(positions).reshape(-1, len(contract.JOINT_NAMES))
    for i, name in enumerate(contract.JOINT_NAMES):
        bottom.plot(seconds, angles[:, i], label=name)
    bottom.set(
        xlabel="time in episode (s)",
        ylabel="joint angle (rad)",
        title=f"Episode {row.index}: {row.steps} steps, return {row.episode_return:.1f}, "
        f"{row.outcome}",
    )
    bottom.legend(ncol=4)
    fig.savefig(target, dpi=100)
    plt.close(fig)
    return target


# Render

REWARD_ATOL = 1e-6  # a replayed reward further than this from the recorded one: not the same run


def render_bag_episode(
    path: str | Path,
    out: str | Path,
    episode: int = 0,
    every: int = 2,
    scale: float = 0.5,
    namespace: str | None = None,
    mode: str = "lockstep",
    overwrite: bool = False,
) -> int:
    """Episode `episode` of the bag as an animated GIF drawn by the env's own renderer (see
    `render.render_episode` for `every` and `scale`); the frame count, `render.frame_count`
    of the episode's steps.

    The recorded actions are replayed in a fresh env from `reset(seed=seed)`. The sim builds a
    fresh env only when it (re)seeds; its later episodes continue the RNG and Box2D's world, so
    every episode since then is replayed first, and each replayed reward must equal the
    recorded one. Reseeds the episode messages do not show (the seed set to the same value, a
    changed `hardcore`) are found by the replay: an episode that diverges in the continued env
    is retried in a fresh one (the hardcore setting so far, then the other).
    """
    from walker_ros import render
    from walker_ros.walker_env import FPS, make_env

    if every < 1 or not 0 < scale <= 1:
        raise BagError(f"need every >= 1 and 0 < scale <= 1, got every={every}, scale={scale}")
    target = _new_file(out, ".gif", overwrite)
    report = episodes(path, namespace)
    rows = report.rows
    position = next((i for i, r in enumerate(rows) if r.index == episode), None)
    if position is None:
        indexes = [r.index for r in rows]
        raise BagError(f"no episode {episode} in {path} (episodes: {indexes})")
    first = position  # back to the sim's last visible (re)seed: index 0 or another seed
    while (
        first > 0
        and rows[first - 1].index == rows[first].index - 1
        and rows[first - 1].seed == rows[first].seed
    ):
        first -= 1
    data = transitions(path, report.namespace, mode)
    actions, rewards = {}, {}
    for m in range(first, position + 1):
        row = rows[m]
        steps = (data.stamp > row.start_ns) & (data.stamp <= row.end_ns)
        if steps.sum() != row.steps:
            raise BagError(
                f"episode {row.index} has {steps.sum()} of its {row.steps} steps in {path} "
                "(messages missing): it cannot be replayed"
            )
        actions[m], rewards[m] = data.action[steps], data.reward[steps]

    def replay(env, m: int, fresh: bool, frames: list | None = None) -> str | None:
        """Episode m in `env` (reseeded if `fresh`): None, or how it differs from the bag."""
        row = rows[m]
        env.reset(seed=row.seed if fresh else None)
        got, *ends = render.play(env, actions[m], every, scale, frames)
        return _divergence(got, rewards[m], tuple(ends), row.outcome)

    # Without drawing: where the sim built a fresh env (and whether hardcore).
    starts: dict[int, bool] = {}
    env, hardcore = None, False
    try:
        for m in range(first, position + 1):
            failure = None if env is None else replay(env, m, fresh=False)
            if env is not None and failure is None:
                continue
            for candidate in (hardcore, not hardcore):
                if env is not None:
                    env.close()
                env = make_env(candidate)
                problem = replay(env, m, fresh=True)
                if problem is None:
                    starts[m], hardcore = candidate, candidate
                    break
                failure = failure or problem
            else:
                raise BagError(
                    f"episode {rows[m].index} of {path} does not replay: {failure} (the bag must "
                    f"hold every episode since the sim was seeded, and the sim run in {mode} mode)"
                )
    finally:
        if env is not None:
            env.close()

    # Again from the last fresh env, drawing the chosen episode only.
    start = max(starts)
    frames: list = []
    env = make_env(starts[start], render_mode="rgb_array")
    try:
        for m in range(start, position + 1):
            failure = replay(env, m, m == start, frames if m == position else None)
            if failure is not None:  # drawing changed the physics: never seen
                raise BagError(f"episode {rows[m].index} replays differently when drawn: {failure}")
    finally:
        env.close()
    render.save_gif(frames, target, every, FPS)
    return len(frames)


def _divergence(
    got: list[float], recorded: np.ndarray, ends: tuple[bool, bool], outcome: str
) -> str | None:
    """None if a replay reproduces an episode of the bag, else how it differs (for a message)."""
    for step, (mine, theirs) in enumerate(zip(got, recorded), 1):
        if abs(mine - theirs) > REWARD_ATOL:
            return f"step {step} gives reward {mine:.6f}, the bag {theirs:.6f}"
    if len(got) < len(recorded):
        return f"it ends after {len(got)} of its {len(recorded)} steps"
    if ends != OUTCOME_TERMINATES.get(outcome, (False, False)):
        return f"it does not end as the bag's ({outcome})"
    return None


# Repair


@dataclass
class _RawTopic:
    name: str
    msgtype: str
    msgdef: str
    qos: list[Qos]


def _scan_mcap(file: Path) -> tuple[dict[int, _RawTopic], list[tuple[int, int, bytes]], bool]:
    """Every complete record of an MCAP file, also one cut off by a kill (no summary)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, Schema] = {}
    topics: dict[int, _RawTopic] = {}
    messages: list[tuple[int, int, bytes]] = []
    compressed = False

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = schemas.get(record.schema_id)
            qos = record.metadata.get("offered_qos_profiles", "")
            topics[record.id] = _RawTopic(
                record.topic,
                schema.name if schema else "",
                schema.data.decode() if schema else "",
                parse_qos(qos) if qos else [],
            )
        elif isinstance(record, Message):
            messages.append((record.channel_id, record.log_time, bytes(record.data)))

    with file.open("rb") as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    compressed = compressed or record.compression not in ("", "none")
                    for inner in breakup_chunk(record):
                        take(inner)
                else:
                    take(record)
        except (McapError, EOFError, struct.error, ValueError):
            pass  # the record a kill cut off: everything before it is in
    return topics, messages, compressed


def _scan_sqlite3(file: Path) -> tuple[dict[int, _RawTopic], list[tuple[int, int, bytes]], bool]:
    try:
        with sqlite3.connect(f"file:{file}", uri=True) as db:
            definitions = dict(
                db.execute("SELECT topic_type, encoded_message_definition FROM message_definitions")
            )
            topics = {
                tid: _RawTopic(
                    name, msgtype, definitions.get(msgtype, ""), parse_qos(qos) if qos else []
                )
                for tid, name, msgtype, qos in db.execute(
                    "SELECT id, name, type, offered_qos_profiles FROM topics"
                )
            }
            messages = list(
                db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id")
            )
    except sqlite3.Error as err:
        raise BagError(f"cannot read {file}: {err}") from None
    compressed = any(data[:4] == ZSTD_MAGIC for _, _, data in messages[:1])
    return topics, messages, compressed


def reindex(path: str | Path) -> BagInfo:
    """Rebuild a bag left without metadata.yaml (its recorder was killed): every complete
    message in its data files goes into a fresh, indexed file, then the metadata is written.
    The data files are replaced only once the new bag is complete."""
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"no bag folder at {bag}")
    if (bag / "metadata.yaml").exists():
        raise BagError(f"{bag} has a metadata.yaml already: nothing to reindex")
    files = sorted(f for f in bag.iterdir() if f.suffix in SUFFIXES)
    storages = {SUFFIXES[f.suffix] for f in files}
    if not files:
        raise BagError(f"{bag} holds no .mcap or .db3 file to reindex")
    if len(storages) > 1:
        raise BagError(f"{bag} mixes .mcap and .db3 files")
    storage = storages.pop()
    scan = _scan_mcap if storage == "mcap" else _scan_sqlite3

    work = bag.parent / f".{bag.name}.reindex"
    if work.exists():
        raise BagError(f"{work} exists (an interrupted reindex?): remove it and retry")
    work.mkdir()
    try:
        writer = None
        for file in files:
            topics, messages, compressed = scan(file)
            if writer is None:
                writer = BagWriter(work / bag.name, storage, "zstd" if compressed else "none")
                writer.open()
                connections: dict[tuple[str, str], Connection] = {}
            by_id = {}
            for tid, topic in topics.items():
                key = (topic.name, topic.msgtype)
                if key not in connections:
                    connections[key] = _add_raw_topic(writer, topic)
                by_id[tid] = connections[key]
            for tid, t, data in messages:
                if tid in by_id:
                    if data[:4] == ZSTD_MAGIC:
                        data = _zstd_decompress(data)
                    writer.write(by_id[tid], t, data)
        assert writer is not None
        writer.close()
        new_file = next(f for f in (work / bag.name).iterdir() if f.suffix in SUFFIXES)
        for file in files:
            file.unlink()
        new_file.replace(bag / new_file.name)
        (work / bag.name / "metadata.yaml").replace(bag / "metadata.yaml")
    finally:
        _remove_tree(work)
    return info(bag)


def _add_raw_topic(writer: BagWriter, topic: _RawTopic) -> Connection:
    if topic.msgtype in typestore().fielddefs:
        return writer.add_topic(topic.name, topic.msgtype, topic.qos)
    if not topic.msgdef:
        raise BagError(f"topic {topic.name}: type {topic.msgtype} has no definition in the bag")
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(topic.msgdef, topic.msgtype))
    msgdef, _ = store.generate_msgdef(topic.msgtype, ros_version=2)
    return writer.add_connection(
        topic=topic.name,
        msgtype=topic.msgtype,
        msgdef=msgdef,
        rihs01=store.hash_rihs01(topic.msgtype),
        offered_qos_profiles=topic.qos,
    )


def _zstd_decompress(data: bytes) -> bytes:
    try:
        from compression import zstd  # Python >= 3.14
    except ImportError:
        from backports import zstd  # what rosbags uses before 3.14

    return zstd.decompress(data)


def _remove_tree(folder: Path) -> None:
    if not folder.exists():
        return
    for child in sorted(folder.rglob("*"), key=lambda p: len(p.parts), reverse=True):
        child.rmdir() if child.is_dir() else child.unlink()
    folder.rmdir()
