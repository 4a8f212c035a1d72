"""Waiting for named subscribers: a publisher holds its first message until they match.

Named nodes rather than a count: a count cannot tell the recorder from a policy or a stray
`ros2 topic echo` (and differs per topic), while a name says whom a run waits for, as
`ros2 launch` dependencies do. The graph (`get_subscriptions_info_by_topic`) names the nodes;
the publisher's matched count (`get_subscription_count`) says its writer found every reader the
graph shows: a message published then reaches each of them (reliable, volatile QoS)."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher

AUDIENCE_PERIOD = 0.02  # s between looks at the graph while a node waits


def full_node_name(node: Node, name: str) -> str:
    """`/ns/name` for `name` as given: absolute, or relative to `node`'s namespace."""
    if name.startswith("/"):
        return name
    namespace = node.get_namespace().rstrip("/")
    return f"{namespace}/{name}"


class Audience:
    """The subscriber nodes `names` (full or relative names) on `publishers`."""

    def __init__(self, node: Node, names: list[str], publishers: list[Publisher]):
        self.node = node
        self.names = {full_node_name(node, n) for n in names}
        self.publishers = publishers

    def missing(self) -> list[str]:
        """`node on topic` for every named node not yet matched; empty once all are."""
        missing = []
        for pub in self.publishers:
            infos = self.node.get_subscriptions_info_by_topic(pub.topic_name)
            present = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos}
            matched = pub.get_subscription_count() >= len(infos)
            missing += [
                f"{name} on {pub.topic_name}"
                for name in sorted(self.names)
                if name not in present or not matched
            ]
        return missing

    def acknowledged(self) -> bool:
        """Whether every reader of every publisher acknowledged all it was sent: both sides
        of each match are up (a reader's side can lag its writer's, and then gets what it
        missed in a burst, late)."""
        return all(pub.wait_for_all_acked(Duration(seconds=0)) for pub in self.publishers)

    def ready(self) -> bool:
        """Whether every named node matched (then logged); while not, a line every 5 s."""
        missing = self.missing()
        if missing:
            self.node.get_logger().info(
                f"waiting for subscribers: {', '.join(missing)}", throttle_duration_sec=5.0
            )
            return False
        self.node.get_logger().info(f"subscribers matched: {', '.join(sorted(self.names))}")
        return True
