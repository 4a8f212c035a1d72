"""Reading bags: what `ros2 bag info` reports, whether every sim step is in, and the walker's
topics found by their contract names."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection
from ruamel.yaml import YAML, YAMLError

from walker_ros.bags.common import STEP_NS, BagError, typestore
from walker_ros.bags.writing import LOG_TIME_KEY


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
    log_time: str = ""  # custom_data[LOG_TIME_KEY]: receive_time or sim_time ("": not said)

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
            log_time=(meta.get("custom_data") or {}).get(LOG_TIME_KEY, ""),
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


def format_info(bag: BagInfo, steps: Sequence[StepCoverage] = ()) -> str:
    """The text `ros2 bag info` prints for this bag (Jazzy's layout, labels in 19 columns),
    then the log time's clock, if the metadata says it, and each walker's `steps`."""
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
    if bag.log_time:
        lines.append(f"{'Log time:':<19}{bag.log_time}")
    lines += [format_steps(coverage) for coverage in steps]
    return "\n".join(lines) + "\n"


class Reader:
    """AnyReader over one bag, with the walker's topics found by their contract names."""

    def __init__(self, path: str | Path, namespace: str | None = None):
        from rosbags.highlevel import AnyReader, AnyReaderError

        self.bag = _bag_dir(path)
        self.reader = AnyReader([self.bag], default_typestore=typestore())
        try:
            self.reader.open()
        except (AnyReaderError, OSError) as err:
            raise BagError(f"cannot read bag {self.bag}: {err}") from None
        self.wanted = namespace
        self.namespaces = _walker_namespaces(self.reader.connections)

    @cached_property
    def namespace(self) -> str:
        """The walker read (the one asked for, or the only one in the bag)."""
        return _pick_namespace(self.namespaces, self.wanted, self.bag)

    def topic(self, relative: str) -> str:
        return relative if relative.startswith("/") else f"{self.namespace}/{relative}"

    def messages(self, relatives: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(contract name, bag time, message) in bag order (the order the recorder got them)."""
        wanted = {self.topic(r): r for r in relatives}
        connections = [c for c in self.reader.connections if c.topic in wanted]
        deserialize = self.reader.deserialize
        for connection, t, raw in self.reader.messages(connections=connections):
            # A reindexed bag can hand back other topics' messages too (seen with the
            # latched robot_description): keep to the ones asked for.
            if connection.topic in wanted:
                yield wanted[connection.topic], t, deserialize(raw, connection.msgtype)

    def close(self) -> None:
        self.reader.close()

    def __enter__(self) -> Reader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _walker_namespaces(connections: Sequence[Connection]) -> list[str]:
    """The namespaces of the walkers in a bag: the prefixes before `/joint_states`."""
    suffix = "/joint_states"  # contract.JOINT_STATES, without importing rclpy
    return sorted({c.topic[: -len(suffix)] for c in connections if c.topic.endswith(suffix)})


def _pick_namespace(found: list[str], wanted: str | None, bag: Path) -> str:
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


# Completeness


@dataclass(frozen=True)
class StepCoverage:
    """The sim steps one walker's sensor stream holds. The sim stamps step k at k * STEP_NS
    (`contract.stamp`), from step 1: a complete recording holds every step from 1 to its last,
    each with all six sensor messages."""

    namespace: str
    last: int  # the latest step a sensor message is stamped with (0: none)
    missing: tuple[tuple[int, int], ...]  # (first, last) of each run of steps not all there

    @property
    def complete(self) -> bool:
        return self.last > 0 and not self.missing


def step_coverage(path: str | Path) -> tuple[StepCoverage, ...]:
    """A StepCoverage for each walker in the bag, from the sensors' header stamps."""
    from walker_ros import cdr, contract

    with Reader(path) as reader:
        steps = {ns: [set() for _ in contract.SENSOR_TOPICS] for ns in reader.namespaces}
        by_topic: dict[str, set[int]] = {
            f"{ns}/{topic}": seen
            for ns, sets in steps.items()
            for (_, _, topic), seen in zip(contract.SENSOR_TOPICS, sets)
        }
        connections = [c for c in reader.reader.connections if c.topic in by_topic]
        for connection, _, raw in reader.reader.messages(connections=connections):
            try:
                by_topic[connection.topic].add(cdr.stamp_ns(raw) // STEP_NS)
            except cdr.CdrError:
                continue  # not little-endian CDR: no stamp the sim wrote
    result = []
    for ns, sets in steps.items():
        last = max((max(seen) for seen in sets if seen), default=0)
        result.append(StepCoverage(ns, last, _gaps(set.intersection(*sets), last)))
    return tuple(result)


def _gaps(present: Iterable[int], last: int) -> tuple[tuple[int, int], ...]:
    """The runs of steps 1..last that are not in `present`."""
    gaps, expected = [], 1
    for step in sorted(k for k in present if k >= 1):
        if step > expected:
            gaps.append((expected, step - 1))
        expected = step + 1
    if expected <= last:
        gaps.append((expected, last))
    return tuple(gaps)


def format_steps(coverage: StepCoverage) -> str:
    """One line: a walker's steps, complete, or incomplete with the missing ranges."""
    label = f"Walker {coverage.namespace or '/'}:"
    if not coverage.last:
        text = "no sim steps"
    elif coverage.complete:
        text = f"sim steps 1-{coverage.last}, complete"
    else:
        runs = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in coverage.missing)
        text = f"sim steps 1-{coverage.last}, incomplete: missing steps {runs}"
    return f"{label:<19}{text}"
