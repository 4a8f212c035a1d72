"""The `sim` node: Gymnasium's BipedalWalker as a ROS 2 robot (see msg_docs/ for the topics)."""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu, JointState, LaserScan, Range
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from walker_ros import cdr, contract, robot_model, visualization
from walker_ros.nodes.conditions import declare_conditions
from walker_ros.nodes.spin import STEADY_CLOCK, StartupError, run
from walker_ros.perturbations import PerturbedWalker
from walker_ros.walker_env import DT, Step

MODES = ("realtime", "lockstep")
# Read once when the node starts (seed, hardcore and auto_reset apply at run time).
STARTUP_PARAMETERS = (
    "mode",
    "real_time_factor",
    "command_timeout",
    "resend_period",
    "publish_clock",
    "markers_every",
    "camera_every",
    "publish_joint_tf",
    "wait_for_command",
)


class SimNode(Node):
    """Steps the env at 50 Hz x real_time_factor (`realtime`) or once per command
    (`lockstep`) and publishes what the robot senses after every physics step."""

    def __init__(self, **kwargs):
        super().__init__("sim", **kwargs)
        self.mode = self.declare_parameter("mode", "realtime").value
        self.real_time_factor = self.declare_parameter("real_time_factor", 1.0).value
        self.declare_parameter("seed", 0)
        self.declare_parameter("hardcore", False)
        self.declare_parameter("auto_reset", True)
        self.command_timeout = self.declare_parameter("command_timeout", 0.5).value
        self.resend_period = self.declare_parameter("resend_period", 1.0).value
        self.publish_clock = self.declare_parameter("publish_clock", True).value
        self.markers_every = self.declare_parameter("markers_every", 0).value
        self.camera_every = self.declare_parameter("camera_every", 0).value
        # false: /tf has odom -> base_link, lidar_link and camera only, and a
        # robot_state_publisher computes the legs from robot_description and joint_states.
        self.publish_joint_tf = self.declare_parameter("publish_joint_tf", True).value
        self.wait_for_command = self.declare_parameter("wait_for_command", True).value
        self.conditions = declare_conditions(self)
        if self.mode not in MODES:
            raise StartupError(f"parameter mode must be one of {MODES}, got {self.mode!r}")
        for name in ("real_time_factor", "command_timeout", "resend_period"):
            if not self.get_parameter(name).value > 0:
                raise StartupError(f"parameter {name} must be > 0")
        for name in ("markers_every", "camera_every"):
            if self.get_parameter(name).value < 0:
                raise StartupError(f"parameter {name} must be >= 0 (0: off)")

        qos = contract.STEP_QOS
        self.joint_pub = self.create_publisher(JointState, contract.JOINT_STATES, qos)
        self.imu_pub = self.create_publisher(Imu, contract.IMU, qos)
        self.twist_pub = self.create_publisher(TwistStamped, contract.TWIST, qos)
        self.scan_pub = self.create_publisher(LaserScan, contract.SCAN, qos)
        self.contact_pubs = [self.create_publisher(Range, n, qos) for n in contract.CONTACTS]
        self.reward_pub = self.create_publisher(Float64, contract.REWARD, qos)
        self.episode_pub = self.create_publisher(DiagnosticArray, contract.EPISODE, qos)
        self.clock_pub = self.create_publisher(Clock, contract.CLOCK, qos)
        self.tf_pub = self.create_publisher(TFMessage, contract.TF, qos)
        self.tf_encoder = cdr.TfEncoder(self.publish_joint_tf, camera=bool(self.camera_every))
        self.description_pub = self.create_publisher(
            String, contract.ROBOT_DESCRIPTION, contract.DESCRIPTION_QOS
        )
        self.description_pub.publish(String(data=robot_model.urdf()))
        # Raw: the sim reads commands and packs the per-step messages as CDR (walker_ros.cdr).
        self.create_subscription(
            Float64MultiArray, contract.COMMANDS, self.on_command, contract.COMMAND_QOS, raw=True
        )
        self.create_service(Trigger, contract.RESET, self.on_reset)
        # Visuals, off by default: with both off the hot path pays one integer check.
        self.visuals = self.markers_every or self.camera_every
        self.render_mode = "rgb_array" if self.camera_every else None
        if self.markers_every:
            self.marker_pub = self.create_publisher(
                MarkerArray, contract.MARKERS, contract.VISUAL_QOS
            )
            self.marker_lifetime = visualization.lifetime_for(self.markers_every)
            self.terrain_due = 0
        if self.camera_every:
            self.image_pub = self.create_publisher(Image, contract.CAMERA, contract.VISUAL_QOS)

        self.rejected_commands = 0
        self.clipped_commands = 0
        self.physics_steps = 0  # global: the clock, never reset
        self.encoder = cdr.StepEncoder()
        self.sim: PerturbedWalker | None = None
        self.seed: int | None = None
        self.episode_index = -1
        self.reseed_requested = False
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.reset_episode()

        self.last_command_time = -np.inf
        # Steady clock: with use_sim_time the sim must not pace itself by its own /clock.
        if self.mode == "realtime":
            self.create_timer(DT / self.real_time_factor, self.on_tick, clock=STEADY_CLOCK)
        else:
            self.create_timer(self.resend_period, self.on_resend_check, clock=STEADY_CLOCK)
        self.get_logger().info(f"sim ready: mode={self.mode}, seed={self.seed}")

    # Episodes

    def reset_episode(self) -> None:
        """New episode. A changed `seed` or `hardcore` parameter applies here.

        Seeding starts a fresh env: Box2D's world keeps state across resets, so in Gymnasium
        itself reset(seed=s) after other episodes differs from a new env's reset(seed=s). A
        fresh world makes a run a function of its seed and actions alone.
        """
        if self.episode_index >= 0 and not self.episode_over:
            self.publish_episode("reset")
        seed = self.get_parameter("seed").value
        hardcore = self.get_parameter("hardcore").value
        reseed = (
            self.sim is None
            or hardcore != self.sim.hardcore
            or seed != self.seed
            or self.reseed_requested
        )
        if reseed:
            if self.sim is not None:
                self.sim.close()
            self.sim = PerturbedWalker(self.conditions, hardcore, render_mode=self.render_mode)
        self.reseed_requested = False
        self.seed = seed
        step = self.sim.reset(seed=seed if reseed else None)
        self.episode_index += 1
        self.episode_return = 0.0
        self.episode_over = False
        self.advance_clock()
        self.publish_step(step, with_reward=False)

    def publish_episode(self, outcome: str) -> None:
        summary = contract.EpisodeSummary(
            self.episode_index,
            self.seed,
            self.sim.episode_steps,
            self.episode_return,
            outcome,
            self.sim.in_force(),
        )
        self.episode_pub.publish(contract.episode_message(summary, self.stamp))

    def command_step(self, action: np.ndarray) -> None:
        """Lockstep: one command, `perturb.control_period` physics steps."""
        start = self.sim.episode_steps
        step = self.sim.step(action)
        self.end_step(step, self.sim.episode_steps - start)

    def tick_step(self) -> None:
        """Realtime: one physics step with the command the motors hold."""
        if not self.episode_over:
            self.end_step(self.sim.physics_step(), 1)

    def end_step(self, step: Step, physics_steps: int) -> None:
        self.episode_return += step.reward
        self.advance_clock(physics_steps)
        if step.done:
            # Before the step's sensors: whoever has the sensors of a final step has (almost
            # surely) its outcome too. DDS orders messages per topic only.
            self.publish_episode(step.outcome)
            self.episode_over = True
        self.publish_step(step, with_reward=True)
        # Lockstep answers every observation with one command, the last one included: that
        # answer starts the next episode (so no command is ever applied to the wrong one).
        if step.done and self.mode == "realtime" and self.get_parameter("auto_reset").value:
            self.reset_episode()

    def advance_clock(self, physics_steps: int = 1) -> None:
        self.physics_steps += physics_steps
        self.stamp = contract.stamp(self.physics_steps)

    def publish_step(self, step: Step, with_reward: bool) -> None:
        self.last_state = step.state
        self.last_frames = self.encoder.encode(step.state, self.stamp)
        self.publish_sensors()
        self.tf_pub.publish(self.tf_encoder.encode(step.state, self.stamp))
        if with_reward:
            self.reward_pub.publish(cdr.float64(step.reward))
        self.last_publish_time = time.monotonic()
        if self.visuals:
            self.publish_visuals(new_episode=not with_reward)

    def publish_visuals(self, new_episode: bool) -> None:
        """Markers every `markers_every` steps and at each reset (the terrain then, and every
        TERRAIN_EVERY steps for late viewers); the camera every `camera_every` steps."""
        n = self.physics_steps
        if self.markers_every and (new_episode or n % self.markers_every == 0):
            terrain = new_episode or n >= self.terrain_due
            if terrain:
                self.terrain_due = n + visualization.TERRAIN_EVERY
            self.marker_pub.publish(
                visualization.scene_markers(
                    self.sim.env, self.stamp, terrain=terrain, lifetime_s=self.marker_lifetime
                )
            )
        if self.camera_every and n % self.camera_every == 0:
            self.image_pub.publish(visualization.render_image(self.sim.env.render(), self.stamp))

    def publish_sensors(self) -> None:
        frames = self.last_frames
        if self.publish_clock:
            self.clock_pub.publish(cdr.clock(self.stamp))
        self.joint_pub.publish(frames.joint_states)
        self.imu_pub.publish(frames.imu)
        self.twist_pub.publish(frames.twist)
        self.scan_pub.publish(frames.scan)
        for pub, frame in zip(self.contact_pubs, frames.contacts):
            pub.publish(frame)

    # Callbacks

    def on_command(self, data: bytes) -> None:
        try:
            action, clipped = contract.effort_to_action(cdr.float64_array_data(data))
        except (contract.CommandError, cdr.CdrError) as err:
            self.rejected_commands += 1
            self.get_logger().warning(
                f"rejected command ({self.rejected_commands} so far): {err}",
                throttle_duration_sec=5.0,
            )
            return
        if clipped:
            self.clipped_commands += 1
            self.get_logger().warning(
                f"clipped efforts to +-{contract.MAX_EFFORT} N*m "
                f"({self.clipped_commands} commands so far)",
                throttle_duration_sec=5.0,
            )
        if self.mode == "lockstep":
            if not self.episode_over:
                self.command_step(action)
            elif self.get_parameter("auto_reset").value:
                self.reset_episode()
            else:
                self.rejected_commands += 1
                self.get_logger().warning(
                    "episode over and auto_reset is off: call the reset service",
                    throttle_duration_sec=5.0,
                )
        elif self.sim.receive(action):  # False: the command was lost (perturb.command_drop)
            self.last_command_time = time.monotonic()

    def on_tick(self) -> None:
        """Realtime: one physics step; before the first command (wait_for_command) the walker
        holds still and its first observation is repeated every resend_period."""
        if self.wait_for_command and self.last_command_time == -np.inf:
            self.on_resend_check()
            return
        if time.monotonic() - self.last_command_time > self.command_timeout:
            self.sim.release()
        self.tick_step()

    def on_resend_check(self) -> None:
        """Lockstep: a policy that missed the last observation (started late, or its command
        was sent before discovery finished) gets it again, so nobody waits forever."""
        if time.monotonic() - self.last_publish_time >= self.resend_period:
            self.publish_sensors()
            self.last_publish_time = time.monotonic()

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Setting `seed`, even to its current value, reseeds at the next reset (as
        Gymnasium's reset(seed=...) does). Start-up parameters refuse a change rather than
        accept one that would do nothing."""
        fixed = [p.name for p in params if p.name in STARTUP_PARAMETERS]
        if fixed:
            return SetParametersResult(
                successful=False, reason=f"{', '.join(fixed)}: set at start-up only"
            )
        if any(p.name == "seed" for p in params):
            self.reseed_requested = True
        return SetParametersResult(successful=True)

    def on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.reset_episode()
        response.success = True
        # The stamp lets a client tell the new episode's first observation from older ones.
        response.message = (
            f"episode {self.episode_index} started at {contract.stamp_ns(self.stamp)} ns"
        )
        return response


def main(args: list[str] | None = None) -> int:
    return run(SimNode, args)
