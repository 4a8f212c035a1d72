"""The `recorder` node: the walker's topics into a rosbag2 bag (MCAP or sqlite3), bytes as they
came off the wire (`raw=True`: nothing is deserialized or serialized again)."""

from __future__ import annotations

import contextlib
import importlib
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from walker_ros import bags, cdr, contract
from walker_ros.nodes.parameters import declare
from walker_ros.nodes.spin import STEADY_CLOCK, StartupError, run

DEFAULT_TOPICS = list(contract.TOPIC_TYPES)
DEPTH = 1000  # per topic: a lockstep burst while the disk is slow must not drop any
DISCOVERY_PERIOD = 0.5  # s, looking for topics not seen yet
FLUSH_PERIOD = 1.0  # s: at most this much is lost to a SIGKILL (then `walker-ros bag reindex`)
# A sim-time stamp this close to the wall clock is none: sim time counts from 0, and a run
# would have to go on for decades to get here.
WALL_CLOCK_SPAN_NS = 365 * 24 * 3600 * 10**9


def default_output() -> str:
    """walker_ros_YYYYmmdd_HHMMSS in the working directory (-2, -3... if taken this second)."""
    base = time.strftime("walker_ros_%Y%m%d_%H%M%S")
    name, n = base, 1
    while Path(name).exists():
        n += 1
        name = f"{base}-{n}"
    return name


def type_name(msg_type) -> str:
    """'sensor_msgs/msg/JointState' for the class sensor_msgs.msg.JointState."""
    package = msg_type.__module__.split(".")[0]
    return f"{package}/msg/{msg_type.__name__}"


def import_type(name: str):
    package, kind, cls = name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), cls)


def _qos_time(duration) -> QosTime:
    sec, nsec = divmod(duration.nanoseconds, 1_000_000_000)
    return QosTime(sec, nsec)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbag2 metadata writes it (the rmw enums' values)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=profile.depth,
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


class RecorderNode(Node):
    """Records `topics` into `output`. The contract's topics are subscribed with their types at
    start-up, before any publisher exists, so a run started once the recorder is ready is in
    the bag from its first message; other topics are subscribed when discovery finds them.

    Log times: when a message was received (rosbag2's default), or with `use_sim_time` the sim
    time it carries: its header stamp, the /clock value, or for a message without either (or
    stamped in wall time) the latest such time received (0 before the first)."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        output_doc = "bag folder (default walker_ros_YYYYmmdd_HHMMSS); never overwritten"
        output = declare(self, "output", "", output_doc) or default_output()
        storage = declare(self, "storage", "mcap", "bag storage", choices=tuple(bags.STORAGES))
        compression = declare(
            self,
            "compression",
            "none",
            "zstd: MCAP chunks, or each sqlite3 message",
            choices=bags.COMPRESSIONS,
        )
        topics_doc = "topics to record; the contract's are subscribed at start-up"
        topics = declare(self, "topics", DEFAULT_TOPICS, topics_doc)
        split_duration = declare(
            self, "split_duration", 0.0, "seconds per bag, then OUTPUT_1, ...; 0: off", minimum=0.0
        )
        split_size = declare(
            self, "split_size", 0, "bytes per bag, then OUTPUT_1, ...; 0: off", minimum=0
        )
        if not topics:
            raise StartupError("parameter topics is empty: nothing to record")

        self.topics = {self.resolve(t): t for t in topics}  # resolved -> as given
        self.known = {self.resolve_topic_name(t): c for t, c in contract.TOPIC_TYPES.items()}
        self.subscribed: dict[str, str] = {}  # resolved name -> type name
        self.last_t = 0  # receive time: the last log time
        self.sim_now = 0  # sim time: the latest stamp received
        self.sim_time = self.get_parameter("use_sim_time").value
        log_time = bags.SIM_TIME if self.sim_time else bags.RECEIVE_TIME
        try:
            self.writer = bags.SplitWriter(
                Path(output),
                storage,
                compression,
                round(split_duration * 1e9),
                split_size,
                log_time,
            )
        except bags.BagError as err:
            raise StartupError(str(err)) from None
        self.closed = False

        for name in self.topics:
            if name in self.known:
                self.subscribe(name, self.known[name], self.known_qos(name))
        self.discovery = self.create_timer(DISCOVERY_PERIOD, self.discover, clock=STEADY_CLOCK)
        self.create_timer(FLUSH_PERIOD, self.writer.flush, clock=STEADY_CLOCK)
        self.discover()
        self.get_logger().info(
            f"recorder ready: {len(self.topics)} topics into {self.writer.path} "
            f"({storage}, compression {compression})"
        )

    def resolve(self, topic: str) -> str:
        try:
            return self.resolve_topic_name(topic)
        except RuntimeError as err:  # rclpy's RCLError: an invalid name
            message = str(err).split(", at ")[0]
            raise StartupError(f"parameter topics: bad topic name {topic!r}: {message}") from None

    @staticmethod
    def known_qos(name: str) -> QoSProfile:
        """The contract's publishers are reliable: a reliable reader loses nothing. The
        latched robot_description and /tf_static are read transient local, so a URDF or fixed
        frames published before the recorder started are in the bag too."""
        if name.rsplit("/", 1)[-1] in contract.LATCHED_TOPICS:
            return contract.DESCRIPTION_QOS
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )

    def adapted_qos(self, name: str) -> QoSProfile:
        """What `ros2 bag record` picks: reliable / transient-local only if every publisher
        offers it, so the recorder matches all of them."""
        offered = [p.qos_profile for p in self.get_publishers_info_by_topic(name)]
        reliable = offered and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = offered and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    def discover(self) -> None:
        missing = [n for n in self.topics if n not in self.subscribed]
        if not missing:
            self.discovery.cancel()
            return
        graph = dict(self.get_topic_names_and_types())
        for name in missing:
            if name not in graph:
                continue
            msgtype = graph[name][0]
            if msgtype not in bags.typestore().fielddefs:
                self.get_logger().warning(f"not recording {name}: {msgtype} is no Jazzy type")
                self.subscribed[name] = msgtype
                continue
            try:
                cls = import_type(msgtype)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"not recording {name}: cannot import {msgtype}")
                self.subscribed[name] = msgtype
                continue
            self.subscribe(name, cls, self.adapted_qos(name))
            self.get_logger().info(f"recording {name} ({msgtype})")

    def subscribe(self, name: str, cls, qos: QoSProfile) -> None:
        msgtype = type_name(cls)
        self.subscribed[name] = msgtype
        self.create_subscription(cls, name, self.make_callback(name, msgtype), qos, raw=True)

    def receive_time(self, data: bytes) -> int:
        """Now, strictly after the last log time: the bag's order is the order things arrived
        (bags.transitions() pairs commands and rewards with observations by it)."""
        t = time.time_ns()
        if t <= self.last_t:
            t = self.last_t + 1
        self.last_t = t
        return t

    def sim_stamp(self, data: bytes) -> int:
        """The stamp a message starts with (a Header's, or a Clock's), now the latest; the
        latest sim time for one stamped in wall time by a node on the wall clock (a trainer
        without use_sim_time), which would end a bag of seconds decades later."""
        with contextlib.suppress(cdr.CdrError):  # not little-endian CDR: the latest sim time
            stamp = cdr.stamp_ns(data)
            if abs(stamp - time.time_ns()) > WALL_CLOCK_SPAN_NS:
                self.sim_now = stamp
        return self.sim_now

    def latest_sim_time(self, data: bytes) -> int:
        """For a message with no stamp of its own."""
        return self.sim_now

    def make_callback(self, name: str, msgtype: str):
        writer = self.writer
        if not self.sim_time:
            log_time = self.receive_time
        elif bags.starts_with_stamp(msgtype):
            log_time = self.sim_stamp
        else:
            log_time = self.latest_sim_time
        added = False
        write = writer.write

        def record(data: bytes) -> None:
            nonlocal added
            if self.closed:
                return
            if not added:
                # The connection goes in with the publishers' offered QoS, known by now.
                offered = self.get_publishers_info_by_topic(name)
                qos = [to_bag_qos(p.qos_profile) for p in offered] or [
                    to_bag_qos(contract.STEP_QOS)
                ]
                writer.add_topic(name, msgtype, qos)
                added = True
            write(name, log_time(data), data)

        return record

    def close(self) -> None:
        """Close the bag: index and metadata.yaml complete. Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        self.writer.close()
        total = self.writer.messages
        paths = ", ".join(str(p) for p in self.writer.paths)
        self.get_logger().info(f"recorder: {total} messages in {paths}")

    def destroy_node(self) -> None:
        if hasattr(self, "writer"):
            self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(RecorderNode, args)
