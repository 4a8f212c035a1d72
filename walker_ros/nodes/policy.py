"""Policy nodes: sensors in, effort commands out, for every learner (one class, one act())."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import ClassVar

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from walker_ros import cdr, contract
from walker_ros.contract import Act
from walker_ros.deployment.models import (
    MODELS_DIR,
    ON_A_ROBOT,
    SHIPPED,
    default_model,
    model_path,
)
from walker_ros.deployment.policies import load_act, runs_onnx
from walker_ros.errors import ModelError
from walker_ros.nodes import stopping
from walker_ros.nodes.audience import AUDIENCE_PERIOD, Audience
from walker_ros.nodes.parameters import declare, declare_names
from walker_ros.nodes.spin import STEADY_CLOCK, StartupError, run
from walker_ros.robot.walker_env import DT


class StampSync:
    """Exact-time synchroniser: calls back with the six CDR messages of one stamp once all
    have arrived (`SENSOR_TOPICS` order); older incomplete stamps are dropped."""

    FIELDS = tuple(field for field, _, _ in contract.SENSOR_TOPICS)
    _SLOT: ClassVar[dict[str, int]] = {field: i for i, field in enumerate(FIELDS)}

    def __init__(self, callback: Callable[[int, cdr.SensorFrames], None], keep: int = 32):
        self.callback = callback
        self.keep = keep
        self.pending: dict[int, list] = {}  # stamp -> one slot per field, in FIELDS order

    def add(self, field: str, data: bytes) -> None:
        t = cdr.stamp_ns(data)
        slots = self.pending.get(t)
        if slots is None:
            slots = self.pending[t] = [None] * len(self.FIELDS)
        slots[self._SLOT[field]] = data
        if None not in slots:
            for old in [k for k in self.pending if k <= t]:
                del self.pending[old]
            joint_states, imu, twist, scan, contact_1, contact_2 = slots
            self.callback(
                t, cdr.SensorFrames(joint_states, imu, twist, scan, (contact_1, contact_2))
            )
        elif len(self.pending) > self.keep:
            del self.pending[min(self.pending)]


def subscribe_sensors(node: Node, sync: StampSync) -> None:
    """Feed the six sensor topics of the contract into `sync`, as CDR bytes (raw: rclpy's
    conversion to Python messages would cost more than the physics step)."""

    def add(field: str, data: bytes) -> None:
        try:
            sync.add(field, data)
        except cdr.CdrError as err:
            node.get_logger().warning(
                f"dropped a {field} message: {err}", throttle_duration_sec=5.0
            )

    for field, msg_type, topic in contract.SENSOR_TOPICS:
        node.create_subscription(msg_type, topic, partial(add, field), contract.STEP_QOS, raw=True)


class PolicyNode(Node):
    """Rebuilds the observation with the shared contract and commands `act(obs)`.

    `act` may have a `reset()`: it is called before the first observation of every episode
    (the sim's `episode` message says where one ended), and an `at(step)`: it is told the
    physics step each observation is of, from its stamp. `last_action` is the last command
    sent, as an action in [-1, 1] (zeros before the first). Parameters: `control_period`
    (s, default 0.02) and `latency_budget` (fraction of it, default 0.5): one warning when an
    `act` call takes longer than their product.
    """

    # s: a lockstep resend of the observation last answered is answered again only this long
    # after an answer the sim had matched. Reliable delivery repairs a lost one well within it
    # (Fast DDS heartbeats every 3 s), and a second answer meanwhile would step twice.
    REANSWER_AFTER: ClassVar[float] = 10.0

    def __init__(self, name: str, make_act: Callable[[Node], Act], **kwargs):
        super().__init__(name, **kwargs)
        period_doc = "seconds between commands on the robot (the latency budget's base)"
        period = declare(self, "control_period", DT, period_doc, minimum=0.001)
        budget_doc = "fraction of control_period an act() call may take before one warning"
        budget = declare(self, "latency_budget", 0.5, budget_doc, minimum=0.001)
        self.latency_limit_s = period * budget
        self.act = make_act(self)
        self.last_action = np.zeros(contract.ACT_DIM, dtype=np.float32)
        self.commands = self.create_publisher(
            Float64MultiArray, contract.COMMANDS, contract.COMMAND_QOS
        )
        audience = declare_names(
            self,
            "wait_for_subscribers",
            "nodes (a recorder) that must subscribe to the commands before "
            "the first one is sent (the observation waits)",
        )
        self.audience = Audience(self, audience or [], [self.commands])
        self.waiting = bool(self.audience.names)
        self.held: tuple[int, cdr.SensorFrames] | None = None
        if self.waiting:
            self.audience_timer = self.create_timer(
                AUDIENCE_PERIOD, self.on_audience_check, clock=STEADY_CLOCK
            )
        self.sync = StampSync(self.on_observation)
        subscribe_sensors(self, self.sync)
        self.reset_act = getattr(self.act, "reset", None)
        self.clock = getattr(self.act, "at", None)  # an act that keeps time (RepeatAct)
        self.reset_due, self.episode_end = True, -1
        if self.reset_act is not None:
            self.create_subscription(
                DiagnosticArray, contract.EPISODE, self.on_episode, contract.STEP_QOS
            )
        self.steps = 0
        self.inference_s = 0.0
        self.slowest_s = 0.0
        self.last_stamp, self.answer_matched, self.answered_at = -1, False, -np.inf
        self.create_timer(10.0, self.log_inference_time, clock=STEADY_CLOCK)
        self.get_logger().info(f"{name} ready")

    def on_episode(self, msg: DiagnosticArray) -> None:
        """The episode whose last observation is stamped `msg.header.stamp` is over."""
        self.reset_due, self.episode_end = True, contract.stamp_ns(msg.header.stamp)

    def on_audience_check(self) -> None:
        """wait_for_subscribers: the latest observation held is answered once they match."""
        if not self.audience.ready():
            return
        self.audience_timer.cancel()
        self.waiting = False
        if self.held is not None:
            self.on_observation(*self.held)

    def on_observation(self, t: int, frames: cdr.SensorFrames) -> None:
        if self.waiting:
            self.held = (t, frames)
            return
        if (
            t == self.last_stamp
            and self.answer_matched
            and time.monotonic() - self.answered_at < self.REANSWER_AFTER
        ):
            # A resend that crossed our answer, or one sent while reliable delivery repairs
            # it. Later, a repeat means the answer was lost after all (a restarted sim that
            # began at this stamp).
            return
        self.last_stamp = t
        # Reliable QoS delivers to every reader matched when it is sent (the sim's, once
        # discovery has finished; before that, the answer may be lost and is sent again).
        self.answer_matched = self.commands.get_subscription_count() > 0
        if self.reset_due and t != self.episode_end and self.reset_act is not None:
            self.reset_due = False  # a later stamp (or an earlier one: a restarted sim)
            self.reset_act()
        obs = cdr.to_observation(frames)
        if self.clock is not None:
            self.clock(contract.step_of(t))  # lockstep at control_period p: every p-th step
        start = time.perf_counter()
        action = self.act(obs)
        elapsed = time.perf_counter() - start
        self.inference_s += elapsed
        self.steps += 1
        if elapsed > self.slowest_s:
            self.on_slow_step(elapsed)
        self.last_action = np.clip(action, -1.0, 1.0).astype(np.float32)
        self.commands.publish(cdr.float64_array(contract.action_to_effort(action)))
        self.answered_at = time.monotonic()

    def on_slow_step(self, elapsed: float) -> None:
        """Warn the first time a step's inference exceeds the latency budget."""
        if self.slowest_s <= self.latency_limit_s < elapsed:
            self.get_logger().warning(
                f"step {self.steps}: inference took {1e3 * elapsed:.2f} ms, over the latency "
                f"budget of {1e3 * self.latency_limit_s:.2f} ms (latency_budget x "
                "control_period): on a realtime robot this policy answers late"
            )
        self.slowest_s = elapsed

    def log_inference_time(self) -> None:
        """Off the hot path: a logger call costs more than a whole physics step."""
        if self.steps:
            mean_ms = 1e3 * self.inference_s / self.steps
            self.get_logger().info(
                f"{self.steps} steps, mean inference {mean_ms:.3f} ms, "
                f"slowest {1e3 * self.slowest_s:.3f} ms"
            )


def policy_node(
    act: Act | None = None,
    *,
    make_act: Callable[[PolicyNode], Act] | None = None,
    name: str = "policy",
    **kwargs,
) -> PolicyNode:
    """A policy node that answers every observation with `act(obs)` (see PolicyNode for
    `reset()` and `last_action`). With parameters, pass `make_act(node)` instead: it declares
    them on the node (`node.declare_parameter("gain", 1.0).value`) and returns the act.
    `kwargs` go to rclpy's Node (`context`, `namespace`, `parameter_overrides`)."""
    if (act is None) == (make_act is None):
        raise TypeError("policy_node takes an act or a make_act, not both")
    return PolicyNode(name, make_act or (lambda node: act), **kwargs)


def run_policy(
    act: Act | None = None,
    *,
    make_act: Callable[[PolicyNode], Act] | None = None,
    name: str = "policy",
    args: list[str] | None = None,
) -> int:
    """An executable's main: `policy_node(...)` spun until SIGINT/SIGTERM (exit code 0); a
    `StartupError` raised by `make_act` (a bad parameter) is one `error:` line, exit 2."""
    return run(lambda: policy_node(act, make_act=make_act, name=name), args)


def policy_act(policy: str) -> Callable[[Node], Act]:
    """Node factory hook: parameters `model` (default: the shipped model) and `seed`."""

    def make_act(node: Node) -> Act:
        seed = declare(node, "seed", 0, "seeds the policy's randomness", minimum=0)
        if policy == "random":  # declared, so a model given is an error, not ignored
            model = declare(node, "model", "", "none: random actions take no model")
        else:
            default = str(default_model(policy)) if policy in SHIPPED else ""
            note = f"; {ON_A_ROBOT[policy]}" if policy in ON_A_ROBOT else ""
            model = declare(node, "model", default, f"model file (default: the shipped one{note})")
        try:
            with stopping.exits_at_once():  # a KeyboardInterrupt in torch's C++ import aborts
                act = load_act(policy, model, seed)
        except ModelError as err:
            raise StartupError(str(err)) from None
        if model:  # the file itself, where the parameter is a shipped name
            shown = model if runs_onnx(policy, model) else model_path(policy, model)
            node.get_logger().info(f"{policy} policy from {shown}")
            if policy in ON_A_ROBOT and Path(shown).parent == MODELS_DIR:
                node.get_logger().info(ON_A_ROBOT[policy])
        return act

    return make_act


def _main(policy: str) -> Callable[[list[str] | None], int]:
    def main(args: list[str] | None = None) -> int:
        return run_policy(make_act=policy_act(policy), name=f"{policy}_policy", args=args)

    return main


random_main = _main("random")
td3_main = _main("td3")
lstm_main = _main("lstm")
qlearning_main = _main("qlearning")
mc_main = _main("mc")
ga_main = _main("ga")
dqn_main = _main("dqn")
