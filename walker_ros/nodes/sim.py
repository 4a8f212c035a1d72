"""The `sim` node: Gymnasium's BipedalWalker as a ROS 2 robot (see msg_docs/ for the topics)."""

from __future__ import annotations

import time
from collections import Counter

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu, JointState, LaserScan, Range
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from walker_ros import cdr, contract
from walker_ros.nodes import stopping
from walker_ros.nodes.audience import AUDIENCE_PERIOD, Audience
from walker_ros.nodes.conditions import declare_conditions
from walker_ros.nodes.parameters import declare, declare_names
from walker_ros.nodes.spin import STEADY_CLOCK, run
from walker_ros.robot import robot_model, visualization
from walker_ros.robot.perturbations import PerturbedWalker
from walker_ros.robot.walker_env import DT, Step

MODES = ("realtime", "lockstep")
EPISODE_LOG_THROTTLE = {"realtime": 0.0, "lockstep": 10.0}  # s between episode log lines


class SimNode(Node):
    """Steps the env at 50 Hz x real_time_factor (`realtime`) or once per command
    (`lockstep`) and publishes what the robot senses after every physics step."""

    def __init__(self, **kwargs):
        super().__init__("sim", **kwargs)
        # Read-only unless a change at run time takes effect (see on_parameters_set).
        self.mode = declare(
            self,
            "mode",
            "realtime",
            "realtime: 50 Hz x real_time_factor, holding the last command; "
            "lockstep: one physics step per command",
            choices=MODES,
        )
        self.real_time_factor = declare(
            self,
            "real_time_factor",
            1.0,
            "realtime: the speed-up over 50 Hz",
            read_only=False,
            minimum=0.01,
            maximum=1000.0,
        )
        seed_doc = "the next reset after setting it (even to the same value) reseeds a fresh env"
        declare(self, "seed", 0, seed_doc, read_only=False, minimum=0)
        declare(
            self, "hardcore", False, "BipedalWalkerHardcore-v3 from the next reset", read_only=False
        )
        auto_doc = "start the next episode when one ends (else wait for the reset service)"
        declare(self, "auto_reset", True, auto_doc, read_only=False)
        self.command_timeout = declare(
            self,
            "command_timeout",
            0.5,
            "realtime: seconds without a command before the motors get zero effort",
            read_only=False,
            minimum=0.001,
        )
        self.resend_period = declare(
            self,
            "resend_period",
            1.0,
            "seconds without a publish before the last observation is sent again",
            minimum=0.001,
        )
        clock_doc = "publish /clock (an absolute name: one sim per domain should)"
        self.publish_clock = declare(self, "publish_clock", True, clock_doc)
        self.markers_every = declare(
            self,
            "markers_every",
            0,
            "publish the scene on markers every N physics steps; 0: off",
            read_only=False,
            minimum=0,
        )
        self.camera_every = declare(
            self,
            "camera_every",
            0,
            "publish the env's rendering on camera/image_raw every N physics steps; 0: off",
            read_only=False,
            minimum=0,
        )
        # false: /tf has odom -> base_link, lidar_link and camera only, /tf_static nothing, and a
        # robot_state_publisher computes the legs from robot_description and joint_states.
        self.publish_joint_tf = declare(
            self,
            "publish_joint_tf",
            True,
            "/tf and /tf_static hold the legs too; false: leave them to a robot_state_publisher",
        )
        self.wait_for_command = declare(
            self,
            "wait_for_command",
            True,
            "realtime: hold still until the first command arrives",
        )
        audience = declare_names(
            self,
            "wait_for_subscribers",
            "nodes (a recorder) that must subscribe to every per-step topic "
            "before the first observation is published",
        )
        self.conditions = declare_conditions(self)

        qos = contract.STEP_QOS
        self.joint_pub = self.create_publisher(JointState, contract.JOINT_STATES, qos)
        self.imu_pub = self.create_publisher(Imu, contract.IMU, qos)
        self.twist_pub = self.create_publisher(TwistStamped, contract.TWIST, qos)
        self.scan_pub = self.create_publisher(LaserScan, contract.SCAN, qos)
        self.contact_pubs = [self.create_publisher(Range, n, qos) for n in contract.CONTACTS]
        self.reward_pub = self.create_publisher(Float64, contract.REWARD, qos)
        self.applied_pub = self.create_publisher(JointState, contract.APPLIED, qos)
        self.episode_pub = self.create_publisher(DiagnosticArray, contract.EPISODE, qos)
        self.clock_pub = self.create_publisher(Clock, contract.CLOCK, qos)
        self.tf_pub = self.create_publisher(TFMessage, contract.TF, qos)
        self.description_pub = self.create_publisher(
            String, contract.ROBOT_DESCRIPTION, contract.DESCRIPTION_QOS
        )
        self.description_pub.publish(String(data=robot_model.urdf()))
        if self.publish_joint_tf:  # else a robot_state_publisher latches the feet
            self.tf_static_pub = self.create_publisher(
                TFMessage, contract.TF_STATIC, contract.DESCRIPTION_QOS
            )
            fixed = robot_model.fixed_transforms()
            self.tf_static_pub.publish(contract.tf_message(fixed, contract.stamp(0)))
        # Raw: the sim reads commands and packs the per-step messages as CDR (walker_ros.cdr).
        self.create_subscription(
            Float64MultiArray, contract.COMMANDS, self.on_command, contract.COMMAND_QOS, raw=True
        )
        self.create_service(Trigger, contract.RESET, self.on_reset)
        self.marker_pub: Publisher | None = None
        self.image_pub: Publisher | None = None
        self.setup_visuals()

        self.rejected_commands = 0
        self.clipped_commands = 0
        self.physics_steps = 0  # global: the clock, never reset
        self.encoder = cdr.StepEncoder()
        self.applied_encoder = cdr.AppliedEncoder()
        self.sim: PerturbedWalker | None = None
        self.seed: int | None = None
        self.episode_index = -1
        self.reseed_requested = False
        self.add_post_set_parameters_callback(self.on_parameters_set)
        step_pubs = [self.joint_pub, self.imu_pub, self.twist_pub, self.scan_pub]
        step_pubs += [*self.contact_pubs, self.reward_pub, self.applied_pub]
        step_pubs += [self.episode_pub, self.tf_pub]
        self.audience = Audience(
            self, audience or [], step_pubs + [self.clock_pub] * self.publish_clock
        )
        # wait_for_subscribers: no step until every reader acknowledged the first observation
        # (a reader whose own side matched late gets it in a burst, after later steps of the
        # other topics: the bag's receive order would not pair them); the answer is held.
        self.unacknowledged = False
        self.held_command: bytes | None = None
        if self.audience.names:
            self.audience_timer = self.create_timer(
                AUDIENCE_PERIOD, self.on_audience_check, clock=STEADY_CLOCK
            )
        else:
            self.reset_episode()

        self.last_command_time = -np.inf
        self.command_arrived = False
        # Steady clock: with use_sim_time the sim must not pace itself by its own /clock.
        if self.mode == "realtime":
            self.tick_timer = self.create_timer(
                DT / self.real_time_factor, self.on_tick, clock=STEADY_CLOCK
            )
        else:
            self.create_timer(self.resend_period, self.on_resend_check, clock=STEADY_CLOCK)
        seed = self.get_parameter("seed").value
        self.get_logger().info(f"sim ready: mode={self.mode}, seed={seed}")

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
        with stopping.deferred():  # a stop at start-up waits for Box2D's objects to be whole
            if reseed:
                if self.sim is not None:
                    self.sim.close()
                # Rendering costs nothing until render() is called: camera_every may go on later.
                self.sim = PerturbedWalker(self.conditions, hardcore, render_mode="rgb_array")
            step = self.sim.reset(seed=seed if reseed else None)
        self.reseed_requested = False
        self.seed = seed
        self.episode_index += 1
        self.episode_return = 0.0
        self.late_steps = self.late_run = self.longest_late = 0
        self.late_runs: Counter[int] = Counter()  # ended runs of held steps, by length
        self.episode_over = False
        self.advance_clock()
        self.publish_step(step, with_reward=False)

    def publish_episode(self, outcome: str, fell_at: str = "") -> None:
        summary = contract.EpisodeSummary(
            self.episode_index,
            self.seed,
            self.sim.episode_steps,
            self.episode_return,
            outcome,
            self.sim.in_force(),
            self.late_steps,
            self.longest_late,
            dict(self.late_runs + Counter({self.late_run: 1} if self.late_run else {})),
            "hardcore" if self.sim.hardcore else "normal",
            dict(self.sim.terrain.obstacles),
            fell_at,
        )
        self.episode_pub.publish(contract.episode_message(summary, self.stamp))
        if not summary.steps:  # reset before a step (a trainer's first reset): nothing to say
            return
        # A console is how a launch user sees progress. Lockstep sims serve a learner or an
        # evaluation, which log their own, at hundreds of episodes a minute: throttled there.
        self.get_logger().info(
            summary.console_line(), throttle_duration_sec=EPISODE_LOG_THROTTLE[self.mode]
        )

    def command_step(self, action: np.ndarray) -> None:
        """Lockstep: one command, `perturb.control_period` physics steps."""
        start = self.sim.episode_steps
        step = self.sim.step(action)
        self.end_step(step, self.sim.episode_steps - start)

    def tick_step(self) -> None:
        """Realtime: one physics step with the command the motors hold."""
        if self.episode_over:
            return
        if self.command_arrived:
            if self.late_run:
                self.late_runs[self.late_run] += 1
            self.late_run = 0
        else:
            self.late_steps += 1
            self.late_run += 1
            self.longest_late = max(self.longest_late, self.late_run)
        self.command_arrived = False
        self.end_step(self.sim.physics_step(), 1)

    def end_step(self, step: Step, physics_steps: int) -> None:
        # Stamped with the observation the step went from (lockstep with control_period > 1:
        # the last physics step's efforts).
        efforts = contract.action_to_effort(self.sim.applied)
        self.applied_pub.publish(self.applied_encoder.encode(efforts, self.stamp))
        self.episode_return += step.reward
        self.advance_clock(physics_steps)
        if step.done:
            # Before the step's sensors: whoever has the sensors of a final step has (almost
            # surely) its outcome too. DDS orders messages per topic only.
            self.publish_episode(step.outcome, self.sim.fell_at(step))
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
        if with_reward:
            self.reward_pub.publish(cdr.float64(step.reward))
        self.last_publish_time = time.monotonic()
        if self.visuals:
            self.publish_visuals(new_episode=not with_reward)

    def setup_visuals(self) -> None:
        """Publishers and TF frames for `markers_every` / `camera_every`, at start-up and after
        a change. Visuals are off by default: with both off the hot path pays one check."""
        self.visuals = bool(self.markers_every or self.camera_every)
        if self.markers_every:
            if self.marker_pub is None:
                self.marker_pub = self.create_publisher(
                    MarkerArray, contract.MARKERS, contract.VISUAL_QOS
                )
            self.marker_lifetime = visualization.lifetime_for(self.markers_every)
            self.terrain_due = 0
        if self.camera_every and self.image_pub is None:
            self.image_pub = self.create_publisher(Image, contract.CAMERA, contract.VISUAL_QOS)
        self.tf_encoder = cdr.TfEncoder(self.publish_joint_tf, camera=bool(self.camera_every))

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
        """The last step's clock, sensors and /tf (again, on a resend: a viewer that starts
        while the sim waits for its first command sees the standing walker)."""
        frames = self.last_frames
        if self.publish_clock:
            self.clock_pub.publish(cdr.clock(self.stamp))
        self.joint_pub.publish(frames.joint_states)
        self.imu_pub.publish(frames.imu)
        self.twist_pub.publish(frames.twist)
        self.scan_pub.publish(frames.scan)
        for pub, frame in zip(self.contact_pubs, frames.contacts):
            pub.publish(frame)
        self.tf_pub.publish(self.tf_encoder.encode(self.last_state, self.stamp))

    # Callbacks

    def on_command(self, data: bytes) -> None:
        if self.sim is None:
            return  # no observation is out yet (wait_for_subscribers): an answer to nothing
        if self.unacknowledged:  # wait_for_subscribers: the first observation is not in yet
            self.held_command = data
            return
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
        else:
            self.command_arrived = True  # in time for the next step, lost or not
            if self.sim.receive(action):  # False: the command was lost (perturb.command_drop)
                self.last_command_time = time.monotonic()

    def on_tick(self) -> None:
        """Realtime: one physics step; before the first command (wait_for_command) the walker
        holds still and its first observation is repeated every resend_period."""
        if self.sim is None:
            return  # waiting for wait_for_subscribers
        if self.wait_for_command and self.last_command_time == -np.inf:
            self.on_resend_check()
            return
        if time.monotonic() - self.last_command_time > self.command_timeout:
            self.sim.release()
        self.tick_step()

    def on_resend_check(self) -> None:
        """Lockstep: a policy that missed the last observation (started late, or its command
        was sent before discovery finished) gets it again, so nobody waits forever."""
        if self.sim is None:
            return  # waiting for wait_for_subscribers
        if time.monotonic() - self.last_publish_time >= self.resend_period:
            self.publish_sensors()
            self.last_publish_time = time.monotonic()

    def on_audience_check(self) -> None:
        """wait_for_subscribers: the first episode starts once every named node matched every
        per-step topic; until then nothing is published (the URDF aside, which is latched).
        Then the first command waits until every reader acknowledged the first observation."""
        if self.unacknowledged:
            if not self.audience.acknowledged():
                self.get_logger().info(
                    "waiting for every reader to acknowledge the first observation",
                    throttle_duration_sec=5.0,
                )
                return
            self.audience_timer.cancel()
            self.unacknowledged = False
            if self.held_command is not None:
                self.on_command(self.held_command)
            return
        if not self.audience.ready():
            return
        self.reset_episode()
        self.unacknowledged = True

    def on_parameters_set(self, params: list[Parameter]) -> None:
        """A change at run time takes effect (rclpy has checked its type, range and that it
        is not read-only). Setting `seed`, even to its current value, reseeds at the next
        reset (as Gymnasium's reset(seed=...) does)."""
        names = {p.name for p in params}
        if "seed" in names:
            self.reseed_requested = True
        self.command_timeout = self.get_parameter("command_timeout").value
        if "real_time_factor" in names:
            self.real_time_factor = self.get_parameter("real_time_factor").value
            if self.mode == "realtime":
                self.tick_timer.timer_period_ns = round(DT / self.real_time_factor * 1e9)
        if names & {"markers_every", "camera_every"}:
            self.markers_every = self.get_parameter("markers_every").value
            self.camera_every = self.get_parameter("camera_every").value
            self.setup_visuals()

    def on_reset(self, request: Trigger.Request, response: Trigger.Response):
        if self.sim is None:
            response.message = "waiting for subscribers (wait_for_subscribers)"
            return response
        self.reset_episode()
        response.success = True
        # The stamp lets a client tell the new episode's first observation from older ones.
        response.message = (
            f"episode {self.episode_index} started at {contract.stamp_ns(self.stamp)} ns"
        )
        return response


def main(args: list[str] | None = None) -> int:
    return run(SimNode, args)
