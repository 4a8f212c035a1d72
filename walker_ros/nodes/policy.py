"""Policy nodes: sensors in, effort commands out, for every learner (one class, one act())."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, LaserScan, Range
from std_msgs.msg import Float64MultiArray

from walker_ros import contract
from walker_ros.agents.errors import ModelError
from walker_ros.models import default_model
from walker_ros.nodes.spin import StartupError, run

Act = Callable[[np.ndarray], np.ndarray]
STEADY_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)


class StampSync:
    """Exact-time synchroniser: calls back once all topics of one stamp have arrived."""

    FIELDS = ("joint_states", "imu", "twist", "scan", "contact_1", "contact_2")

    def __init__(self, callback: Callable[[int, contract.SensorMessages], None], keep: int = 32):
        self.callback = callback
        self.keep = keep
        self.pending: dict[int, dict[str, object]] = {}

    def add(self, field: str, msg) -> None:
        t = contract.stamp_ns(msg.header.stamp)
        slots = self.pending.setdefault(t, {})
        slots[field] = msg
        if len(slots) == len(self.FIELDS):
            for old in [k for k in self.pending if k <= t]:
                del self.pending[old]
            self.callback(
                t,
                contract.SensorMessages(
                    slots["joint_states"],
                    slots["imu"],
                    slots["twist"],
                    slots["scan"],
                    (slots["contact_1"], slots["contact_2"]),
                ),
            )
        elif len(self.pending) > self.keep:
            del self.pending[min(self.pending)]


class PolicyNode(Node):
    """Rebuilds the observation with the shared contract and commands `act(obs)`."""

    REANSWER_AFTER = 0.5  # s; a repeated stamp older than this is a resend we must answer

    def __init__(self, name: str, make_act: Callable[[Node], Act], **kwargs):
        super().__init__(name, **kwargs)
        self.act = make_act(self)
        self.commands = self.create_publisher(
            Float64MultiArray, contract.COMMANDS, contract.COMMAND_QOS
        )
        self.sync = StampSync(self.on_observation)
        qos = contract.STEP_QOS
        topics = (
            (JointState, contract.JOINT_STATES),
            (Imu, contract.IMU),
            (TwistStamped, contract.TWIST),
            (LaserScan, contract.SCAN),
            (Range, contract.CONTACTS[0]),
            (Range, contract.CONTACTS[1]),
        )
        for field, (msg_type, topic) in zip(StampSync.FIELDS, topics):
            self.create_subscription(
                msg_type, topic, lambda msg, f=field: self.sync.add(f, msg), qos
            )
        self.steps = 0
        self.inference_s = 0.0
        self.last_stamp, self.last_answer_time = -1, 0.0
        self.create_timer(10.0, self.log_inference_time, clock=STEADY_CLOCK)
        self.get_logger().info(f"{name} ready")

    def on_observation(self, t: int, msgs: contract.SensorMessages) -> None:
        now = time.monotonic()
        if t == self.last_stamp and now - self.last_answer_time < self.REANSWER_AFTER:
            return  # a lockstep resend that crossed our answer: answering twice steps twice
        self.last_stamp, self.last_answer_time = t, now
        obs = contract.to_observation(msgs)
        start = time.perf_counter()
        action = self.act(obs)
        self.inference_s += time.perf_counter() - start
        self.steps += 1
        self.commands.publish(Float64MultiArray(data=contract.action_to_effort(action)))

    def log_inference_time(self) -> None:
        """Off the hot path: a logger call costs more than a whole physics step."""
        if self.steps:
            mean_ms = 1e3 * self.inference_s / self.steps
            self.get_logger().info(f"{self.steps} steps, mean inference {mean_ms:.3f} ms")


def random_act(node: Node) -> Act:
    """The paper's control group: uniform random actions, seeded by parameter `seed`."""
    rng = np.random.default_rng(node.declare_parameter("seed", 0).value)
    return lambda obs: rng.uniform(-1.0, 1.0, contract.ACT_DIM)


def random_main(args: list[str] | None = None) -> int:
    return run(lambda: PolicyNode("random_policy", random_act), args)


def td3_act(node: Node) -> Act:
    """The trained TD3 actor from parameter `model` (default: the model shipped in the package)."""
    import torch

    from walker_ros.agents.td3 import TD3

    torch.set_num_threads(1)
    path = node.declare_parameter("model", str(default_model("td3"))).value
    try:
        agent = TD3.load_policy(path)
    except ModelError as err:
        raise StartupError(str(err)) from None
    node.get_logger().info(f"TD3 policy from {path}")
    return agent.predict


def td3_main(args: list[str] | None = None) -> int:
    return run(lambda: PolicyNode("td3_policy", td3_act), args)
