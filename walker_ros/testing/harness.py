"""Nodes in one process: a context, an EventsExecutor, a lockstep sim, episodes counted.

`walker-ros evaluate --through-ros` and the pytest plugin (`walker_ros.testing`) both run
policies on the sim with this, so a test sees exactly what the command line prints.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from walker_ros import contract
from walker_ros.contract import Act
from walker_ros.evaluation.results import Evaluation
from walker_ros.nodes.policy import PolicyNode, policy_node
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import STEADY_CLOCK, prepare_dds, spin_until_done

N = TypeVar("N", bound=Node)
OnEpisode = Callable[[int, float, str, int], None]


class RosHarness:
    """A fresh context (own domain id, loopback discovery) and EventsExecutor; every node made
    with `add` is destroyed by `close` (or at the end of a `with` block)."""

    def __init__(self, domain_id: int | None = None):
        prepare_dds()
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = EventsExecutor(context=self.context)
        self.nodes: list[Node] = []

    def __enter__(self) -> RosHarness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add(self, node_cls: Callable[..., N], *args: Any, **kwargs: Any) -> N:
        """`node_cls(*args, context=..., **kwargs)`, spun by the executor. Create a node's
        subscriptions in its constructor: EventsExecutor may never serve later ones."""
        node = node_cls(*args, context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def add_sim(self, namespace: str = "", **parameters: Any) -> SimNode:
        """A `sim` node in lockstep (unless `mode` says otherwise) with these parameters
        (`perturb.*` names as they are: `**{"perturb.command_delay": 1}`)."""
        parameters.setdefault("mode", "lockstep")
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        return self.add(SimNode, namespace=namespace, parameter_overrides=overrides)

    def run_episodes(
        self,
        policy: PolicyNode | Act | None,
        episodes: int,
        sim: SimNode | None = None,
        on_episode: OnEpisode | None = None,
        timeout: float | None = None,
    ) -> Evaluation:
        """Spin until the sim ends `episodes` episodes and return them, as `walker-ros
        evaluate` does. `policy`: a policy node already added, an `act(obs)` function
        (wrapped with `policy_node`), or None for one in another process. No `sim`: a
        lockstep sim with the default parameters (seed 0) is added. Raises TimeoutError
        after `timeout` seconds (None: no limit)."""
        namespace = sim.get_namespace() if sim is not None else ""
        if policy is not None and not isinstance(policy, PolicyNode):
            self.add(policy_node, policy, name="evaluated_policy", namespace=namespace)
        result = Evaluation()
        done = Future()

        def on_message(msg: DiagnosticArray) -> None:
            summary = contract.episode_summary(msg)
            if len(result.returns) < episodes:
                result.add(summary.episode_return, summary.outcome, summary.steps, summary.fell_at)
                if on_episode is not None:
                    on_episode(
                        summary.index, summary.episode_return, summary.outcome, summary.steps
                    )
            if len(result.returns) == episodes and not done.done():
                done.set_result(True)

        def listener(**kwargs: Any) -> Node:
            node = Node("episode_listener", **kwargs)
            node.create_subscription(
                DiagnosticArray, contract.EPISODE, on_message, contract.STEP_QOS
            )
            if timeout is not None:
                node.create_timer(
                    timeout, lambda: done.done() or done.set_result(False), clock=STEADY_CLOCK
                )
            return node

        node = self.add(listener, namespace=namespace)
        if sim is None:
            self.add_sim()
        spin_until_done(self.executor, done, self.context)
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()
        if not done.done() or not done.result():
            raise TimeoutError(f"{len(result.returns)} of {episodes} episodes in {timeout} s")
        return result

    def spin_until(self, done: Callable[[], bool], timeout: float = 20.0) -> bool:
        """Spin until `done()`; False if `timeout` seconds pass first."""
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds: float) -> None:
        """Spin for `seconds` (for checks that something does not happen)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.nodes.clear()
        self.context.try_shutdown()
