"""Repairing a bag whose recorder was killed: its metadata rebuilt from the data files."""

from __future__ import annotations

import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from walker_ros.bags.common import BagError, typestore
from walker_ros.bags.reading import BagInfo, info
from walker_ros.bags.writing import RECEIVE_TIME, SIM_TIME, BagWriter, starts_with_stamp

SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"  # a CDR message starts with 00 0x 00 00, never with this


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
    message in its data files goes into a fresh, indexed file, then the metadata is written
    (with the log times' clock found from the data). The data files are replaced only once the
    new bag is complete."""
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
                compression = "zstd" if compressed else "none"
                log_time = _log_time(topics, messages)
                writer = BagWriter(work / bag.name, storage, compression, log_time).open()
                connections: dict[tuple[str, str], Connection] = {}
            by_id = {}
            for tid, topic in topics.items():
                key = (topic.name, topic.msgtype)
                if key not in connections:
                    connections[key] = _add_raw_topic(writer, topic)
                by_id[tid] = connections[key]
            for tid, t, data in messages:
                if tid in by_id:
                    writer.write(by_id[tid], t, _plain(data))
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


def _log_time(topics: dict[int, _RawTopic], messages: list[tuple[int, int, bytes]]) -> str:
    """The clock of the log times: with sim time the first stamped message is logged at its
    stamp, which a receive time (later than any stamp sent to it) never equals."""
    from walker_ros import cdr

    stamped = {tid for tid, topic in topics.items() if starts_with_stamp(topic.msgtype)}
    for tid, t, data in messages:
        if tid in stamped:
            try:
                return SIM_TIME if cdr.stamp_ns(_plain(data)) == t else RECEIVE_TIME
            except cdr.CdrError:
                continue
    return RECEIVE_TIME


def _plain(data: bytes) -> bytes:
    """A message's CDR bytes, decompressed if rosbag2 compressed it on its own."""
    if data[:4] != ZSTD_MAGIC:
        return data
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
