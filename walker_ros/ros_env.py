"""A Gymnasium Env over a sim node's topics: any learner drives the ROS robot in lockstep.

The env talks to one sim (in `namespace`) exactly as a policy node does: it publishes effort
commands, rebuilds the observation from the sensor messages with the shared contract, and
starts episodes with the `reset` service. It turns the sim's `auto_reset` off, so an episode
ends where the learner sees it end, and `reset(seed=s)` sets the sim's `seed` parameter, so a
run over ROS equals a plain Gymnasium env with the same seeds and actions.
"""

from __future__ import annotations

import collections
import re
import time
from collections.abc import Callable
from typing import ClassVar

import gymnasium as gym
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from walker_ros import cdr, contract
from walker_ros.nodes.policy import StampSync, subscribe_sensors
from walker_ros.robot.walker_env import FALL_REWARD, EnvUnavailable, Stopped, make_env

GONE_CHECK_PERIOD = 0.5  # s between looks at the graph while waiting for a sim


class SimNotResponding(EnvUnavailable, TimeoutError):
    """The sim did not answer within the timeout (not running, wrong namespace or domain), or
    it left the graph while the env waited for it."""


class RosWalkerEnv(gym.Env):
    """BipedalWalker-v3 as seen through the sim node's topics."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        namespace: str = "",
        hardcore: bool = False,
        timeout: float = 10.0,
        context: rclpy.Context | None = None,
        executor: Executor | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ):
        """`context`/`executor`: share them to run the env beside other nodes in-process.
        Every wait for the sim ends with `Stopped` once should_stop() is true."""
        reference = make_env(hardcore)
        self.observation_space = reference.observation_space
        self.action_space = reference.action_space
        self.max_episode_steps = reference.spec.max_episode_steps
        reference.close()
        self.timeout = timeout
        self.should_stop = should_stop
        self.owns_context = context is None
        if context is None:
            context = rclpy.Context()
            rclpy.init(context=context)
        self.context = context
        self.node = Node("ros_env", namespace=namespace or "/", context=context)
        self.owns_executor = executor is None
        self.executor = executor or EventsExecutor(context=context)
        self.executor.add_node(self.node)

        self.observations: collections.deque[tuple[int, cdr.SensorFrames]] = collections.deque()
        self.rewards: collections.deque[float] = collections.deque()
        self.outcomes: dict[int, str] = {}
        self.sync = StampSync(lambda t, frames: self.observations.append((t, frames)))
        subscribe_sensors(self.node, self.sync)
        self.sensor_topic = self.node.resolve_topic_name(contract.JOINT_STATES)
        qos = contract.STEP_QOS
        self.node.create_subscription(
            Float64,
            contract.REWARD,
            lambda data: self.rewards.append(cdr.float64_data(data)),
            qos,
            raw=True,
        )
        self.node.create_subscription(DiagnosticArray, contract.EPISODE, self._on_episode, qos)
        self.commands = self.node.create_publisher(
            Float64MultiArray, contract.COMMANDS, contract.COMMAND_QOS
        )
        self.reset_client = self.node.create_client(Trigger, contract.RESET)
        self.parameters_client = self.node.create_client(SetParameters, "sim/set_parameters")
        self.last_stamp = -1
        self.episode_start = 0
        self._set_sim_parameters(auto_reset=False)

    def _on_episode(self, msg: DiagnosticArray) -> None:
        self.outcomes[contract.stamp_ns(msg.header.stamp)] = contract.episode_summary(msg).outcome

    def _spin_until(self, done, what: str) -> None:
        """Spin until done(); a stop, a sim gone from the graph or the timeout end it."""
        now = time.monotonic()
        deadline, gone_check = now + self.timeout, now + GONE_CHECK_PERIOD
        while not done():
            if self.should_stop():
                raise Stopped(f"stopped while waiting for the sim's {what}")
            now = time.monotonic()
            if now > deadline:
                raise SimNotResponding(f"no {what} from the sim within {self.timeout} s")
            if now > gone_check:
                gone_check = now + GONE_CHECK_PERIOD
                if self.last_stamp >= 0 and not self.node.count_publishers(self.sensor_topic):
                    raise SimNotResponding(f"the sim left ({self.sensor_topic} has no publisher)")
            self.executor.spin_once(timeout_sec=0.05)

    def _call(self, client, request, what: str):
        self._spin_until(lambda: client.service_is_ready(), f"{what} service")
        future = client.call_async(request)
        self._spin_until(future.done, f"{what} reply")
        return future.result()

    def _set_sim_parameters(self, **values) -> None:
        request = SetParameters.Request()
        for name, value in values.items():
            if isinstance(value, bool):
                pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
            else:
                pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
            request.parameters.append(ParameterMsg(name=name, value=pv))
        results = self._call(self.parameters_client, request, "set_parameters").results
        if not all(r.successful for r in results):
            raise RuntimeError(f"sim refused parameters {values}: {results}")

    def _next_observation(self) -> np.ndarray:
        """The first complete observation newer than the last one (resends are skipped)."""

        def newer() -> bool:
            while self.observations and self.observations[0][0] <= self.last_stamp:
                self.observations.popleft()
            return bool(self.observations)

        self._spin_until(newer, "observation")
        self.last_stamp, frames = self.observations.popleft()
        return cdr.to_observation(frames)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._set_sim_parameters(seed=int(seed))
        response = self._call(self.reset_client, Trigger.Request(), "reset")
        match = re.search(r"at (\d+) ns", response.message)
        if not response.success or match is None:
            raise RuntimeError(f"sim reset failed: {response.message}")
        self.last_stamp = int(match.group(1)) - 1  # the new episode's first observation
        obs = self._next_observation()
        self.rewards.clear()
        self.episode_start = self.last_stamp
        return obs, {}

    def step(self, action):
        self.send(action)
        return self.receive()

    def send(self, action) -> None:
        """First half of a step: command the sim (a vector of envs sends to all, then
        receives from all, so sims in other processes step in parallel)."""
        efforts = contract.action_to_effort(np.asarray(action, dtype=np.float32))
        self.commands.publish(cdr.float64_array(efforts))

    def receive(self):
        """Second half of a step: what the sim published for it."""
        obs = self._next_observation()
        self._spin_until(lambda: bool(self.rewards), "reward")
        reward = self.rewards.popleft()
        # The outcome is published before the step's sensors; drain what has arrived. A fall
        # (a command's reward includes the -100, whatever perturb.control_period adds to it)
        # or the time limit (physics steps, from the stamps) is certain from here, so wait
        # for its message if it is late.
        for _ in range(3):
            self.executor.spin_once(timeout_sec=0)
        physics_steps = (self.last_stamp - self.episode_start) // contract.stamp_ns(
            contract.stamp(1)
        )
        if reward <= FALL_REWARD / 2 or physics_steps >= self.max_episode_steps:
            self._spin_until(lambda: self.last_stamp in self.outcomes, "episode outcome")
        outcome = self.outcomes.pop(self.last_stamp, None)
        terminated = outcome in ("fell", "finished")
        truncated = outcome == "time_limit"
        return obs, reward, terminated, truncated, {"outcome": outcome or "running"}

    def close(self) -> None:
        if self.node is None:
            return
        if self.owns_executor:
            self.executor.shutdown()
        else:
            self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.node = None
        if self.owns_context:
            self.context.try_shutdown()
