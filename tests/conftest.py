"""Shared fixtures: every test talks DDS on loopback only, in a domain of its own."""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import itertools
import time

import pytest
import rclpy
from rclpy.experimental import EventsExecutor

# Domains 10..99, moved along per test and per process so parallel runs do not meet.
_domains = itertools.count(10 + (os.getpid() * 7) % 60)


def next_domain_id() -> int:
    return 10 + (next(_domains) - 10) % 90


class RosHarness:
    """A fresh context and EventsExecutor; nodes made with `add` are destroyed at the end."""

    def __init__(self):
        self.domain_id = next_domain_id()
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = EventsExecutor(context=self.context)
        self.nodes = []

    def add(self, node_cls, *args, **kwargs):
        node = node_cls(*args, context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, done, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def ros():
    harness = RosHarness()
    yield harness
    harness.close()
