"""Parameters as ROS users expect them (walker_ros/nodes/parameters.py), for every node:
integers for floats accepted, a wrong type or range one `error:` line, descriptors that tell
the truth, and the sim's run-time parameters taking effect."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from visualization_msgs.msg import MarkerArray

from walker_ros import contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.recorder import RecorderNode
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import StartupError
from walker_ros.nodes.trainer import TrainerNode

WALKER_ROS = Path(sys.executable).with_name("walker-ros")
SIM_RUN_TIME = {
    "real_time_factor",
    "command_timeout",
    "markers_every",
    "camera_every",
    "seed",
    "hardcore",
    "auto_reset",
}


def overrides(**params) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in params.items()]


def random_policy(**kwargs) -> PolicyNode:
    return PolicyNode("random_policy", policy_act("random"), **kwargs)


def make_node(ros, kind: str, tmp_path: Path, **params) -> Node:
    """One node of each kind, with what it needs to start."""
    if kind == "sim":
        params.setdefault("mode", "lockstep")
        return ros.add(SimNode, parameter_overrides=overrides(**params))
    if kind == "recorder":
        params.setdefault("output", str(tmp_path / "bag"))
        return ros.add(RecorderNode, parameter_overrides=overrides(**params))
    if kind == "trainer":
        return ros.add(TrainerNode, parameter_overrides=overrides(**params))
    return ros.add(random_policy, parameter_overrides=overrides(**params))


@pytest.mark.parametrize(
    "kind, name, value",
    [
        ("sim", "real_time_factor", 4),
        ("sim", "command_timeout", 1),
        ("recorder", "split_duration", 5),
        ("trainer", "fall_reward", -100),
        ("policy", "latency_budget", 1),
    ],
)
def test_an_integer_is_accepted_for_a_float(ros, tmp_path, kind, name, value):
    node = make_node(ros, kind, tmp_path, **{name: value})
    param = node.get_parameter(name)
    assert param.type_ == Parameter.Type.DOUBLE and param.value == float(value)
    assert node.describe_parameter(name).type == ParameterType.PARAMETER_DOUBLE


@pytest.mark.parametrize(
    "kind, name, value, message",
    [
        ("sim", "seed", 1.5, "parameter seed must be an integer, got 1.5"),
        ("sim", "hardcore", 1, "parameter hardcore must be true or false, got 1"),
        ("sim", "markers_every", 2.0, "parameter markers_every must be an integer, got 2.0"),
        ("sim", "real_time_factor", 0.0, "parameter real_time_factor must be in [0.01, 1000.0]"),
        ("sim", "camera_every", -1, "parameter camera_every must be >= 0, got -1"),
        ("recorder", "topics", "scan", "parameter topics must be a list of strings"),
        ("sim", "wait_for_subscribers", "recorder", "parameter wait_for_subscribers must be a"),
        ("policy", "wait_for_subscribers", 3, "parameter wait_for_subscribers must be a list"),
        ("trainer", "episodes", 0, "parameter episodes must be >= 1, got 0"),
        ("policy", "seed", "x", "parameter seed must be an integer, got 'x'"),
    ],
)
def test_a_wrong_type_or_range_is_a_startup_error(ros, tmp_path, kind, name, value, message):
    with pytest.raises(StartupError) as raised:
        make_node(ros, kind, tmp_path, **{name: value})
    assert str(raised.value).startswith(message)


@pytest.mark.parametrize(
    "args, message",
    [
        (["sim", "-p", "seed:=1.5"], "error: parameter seed must be an integer, got 1.5"),
        (["sim", "-p", "hardcore:=1"], "error: parameter hardcore must be true or false, got 1"),
        (["sim", "-p", "markers_every:=2.0"], "error: parameter markers_every must be an integer"),
        (["random_policy", "-p", "latency_budget:=0.0"], "error: parameter latency_budget must"),
        (["recorder", "-p", "split_size:=-1"], "error: parameter split_size must be >= 0"),
        (["random_policy", "-p", "model:=actor.onnx"], "error: the random policy takes no model"),
    ],
)
def test_the_executables_say_one_error_line_and_exit_2(ros, tmp_path, args, message):
    name, *params = args
    out = subprocess.run(
        [str(WALKER_ROS), name, "--ros-args", *params],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={**os.environ, "ROS_DOMAIN_ID": str(ros.domain_id)},
    )
    assert out.returncode == 2, out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(message), out.stderr
    assert "Traceback" not in out.stderr


FLOAT_AS_INT = ["-p", "command_timeout:=1"]


def test_an_executable_takes_integers_for_floats(ros, tmp_path):
    proc = subprocess.Popen(
        [str(WALKER_ROS), "sim", "--ros-args", "-p", "real_time_factor:=4", *FLOAT_AS_INT],
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "ROS_DOMAIN_ID": str(ros.domain_id)},
    )
    try:
        lines = []
        for line in proc.stderr:  # ends when the process does
            lines.append(line)
            if "sim ready" in line:
                break
        assert "sim ready" in "".join(lines), "".join(lines)
    finally:
        proc.terminate()
        assert proc.wait(timeout=30) == 0


@pytest.mark.parametrize("kind", ["sim", "recorder", "trainer", "policy"])
def test_every_parameter_is_described_and_only_run_time_ones_are_writable(ros, tmp_path, kind):
    node = make_node(ros, kind, tmp_path)
    names = [n for n in node.list_parameters([], 0).names if n != "use_sim_time"]
    assert names
    writable = set()
    for name in names:
        descriptor = node.describe_parameter(name)
        assert descriptor.description, name
        if not descriptor.read_only:
            writable.add(name)
    assert writable == (SIM_RUN_TIME if kind == "sim" else set())


class ParameterClient(Node):
    """What `ros2 param dump` and rqt_reconfigure ask: the node's parameter services."""

    def __init__(self, target: str, **kwargs):
        super().__init__("parameter_client", **kwargs)
        self.list = self.create_client(ListParameters, f"{target}/list_parameters")
        self.get = self.create_client(GetParameters, f"{target}/get_parameters")
        self.describe = self.create_client(DescribeParameters, f"{target}/describe_parameters")

    def call(self, ros, client, request):
        assert ros.spin_until(client.service_is_ready), client.srv_name
        future = client.call_async(request)
        assert ros.spin_until(future.done), client.srv_name
        return future.result()


@pytest.mark.parametrize(
    "kind, params",
    [
        ("sim", {}),
        ("sim", {"wait_for_subscribers": ["recorder"]}),
        ("recorder", {}),
        ("trainer", {}),
        ("policy", {}),
    ],
)
def test_every_parameter_answers_through_the_services_alone_and_all_together(
    ros, tmp_path, kind, params
):
    """rclpy answers a get_parameters request with nothing at all when one name in it has no
    value (`ros2 param dump /sim` printed `ros__parameters: {}`)."""
    node = make_node(ros, kind, tmp_path, **params)
    client = ros.add(ParameterClient, node.get_fully_qualified_name())
    names = client.call(ros, client.list, ListParameters.Request()).result.names
    assert "use_sim_time" in names and len(names) > 1
    every = client.call(ros, client.get, GetParameters.Request(names=names)).values
    assert len(every) == len(names)
    assert all(value.type != ParameterType.PARAMETER_NOT_SET for value in every), names
    for name, value in zip(names, every):
        (alone,) = client.call(ros, client.get, GetParameters.Request(names=[name])).values
        assert alone == value, name
    described = client.call(ros, client.describe, DescribeParameters.Request(names=names))
    assert [d.name for d in described.descriptors] == names
    assert [d.type for d in described.descriptors] == [value.type for value in every]


def test_an_empty_name_list_is_a_typed_read_only_empty_list(ros, tmp_path):
    sim = make_node(ros, "sim", tmp_path)
    param = sim.get_parameter("wait_for_subscribers")
    assert param.type_ == Parameter.Type.STRING_ARRAY and list(param.value) == []
    descriptor = sim.describe_parameter("wait_for_subscribers")
    assert descriptor.read_only and descriptor.type == ParameterType.PARAMETER_STRING_ARRAY


def test_ranges_are_in_the_descriptors(ros, tmp_path):
    sim = make_node(ros, "sim", tmp_path)
    (rtf,) = sim.describe_parameter("real_time_factor").floating_point_range
    assert (rtf.from_value, rtf.to_value) == (0.01, 1000.0)
    (every,) = sim.describe_parameter("markers_every").integer_range
    assert every.from_value == 0
    assert "lockstep" in sim.describe_parameter("mode").additional_constraints


def test_changes_at_run_time_are_checked(ros, tmp_path):
    sim = make_node(ros, "sim", tmp_path)
    (result,) = sim.set_parameters([Parameter("mode", value="realtime")])
    assert not result.successful and "read-only" in result.reason
    (result,) = sim.set_parameters([Parameter("real_time_factor", value=0.0)])
    assert not result.successful and "out of range" in result.reason
    (result,) = sim.set_parameters([Parameter("hardcore", value=1)])
    assert not result.successful and "type" in result.reason
    (result,) = sim.set_parameters([Parameter("command_timeout", value=2)])
    assert result.successful and sim.command_timeout == 2.0
    assert sim.get_parameter("command_timeout").type_ == Parameter.Type.DOUBLE


def step_rate(ros, sim: SimNode, steps: int) -> float:
    """Physics steps per second of steady time, over the next `steps` steps."""
    start, t0 = sim.physics_steps, time.monotonic()
    assert ros.spin_until(lambda: sim.physics_steps >= start + steps, timeout=30)
    return (sim.physics_steps - start) / (time.monotonic() - t0)


def test_real_time_factor_changes_the_step_rate(ros, tmp_path):
    """The timer bounds the rate from above whatever the load (2.5 Hz at 0.05); a busy
    machine only lowers the other rates, which still leave it far behind."""
    sim = make_node(ros, "sim", tmp_path, mode="realtime", wait_for_command=False)
    step_rate(ros, sim, 5)  # under way
    normal = step_rate(ros, sim, 20)  # 50 Hz
    assert sim.set_parameters([Parameter("real_time_factor", value=0.05)])[0].successful
    step_rate(ros, sim, 1)  # the tick already due at the old period
    slow = step_rate(ros, sim, 4)  # 2.5 Hz
    assert sim.set_parameters([Parameter("real_time_factor", value=4)])[0].successful
    assert sim.real_time_factor == 4.0 and sim.tick_timer.timer_period_ns == 5_000_000
    step_rate(ros, sim, 1)
    fast = step_rate(ros, sim, 40)  # 200 Hz
    assert slow < 3.2 < 2 * 3.2 < min(normal, fast), (normal, slow, fast)


class Viewer(Node):
    """Counts markers and camera images."""

    def __init__(self, **kwargs):
        super().__init__("viewer", **kwargs)
        self.markers, self.images = 0, 0
        qos = contract.VISUAL_QOS
        self.create_subscription(MarkerArray, contract.MARKERS, self.on_markers, qos)
        self.create_subscription(Image, contract.CAMERA, self.on_image, qos)

    def on_markers(self, msg: MarkerArray) -> None:
        self.markers += 1

    def on_image(self, msg: Image) -> None:
        self.images += 1


def test_markers_and_camera_go_on_and_off_at_run_time(ros, tmp_path):
    viewer = ros.add(Viewer)
    ros.add(random_policy)
    sim = make_node(ros, "sim", tmp_path)
    assert ros.spin_until(lambda: sim.physics_steps > 50)
    assert not sim.visuals and (viewer.markers, viewer.images) == (0, 0)
    on = [Parameter("markers_every", value=5), Parameter("camera_every", value=10)]
    assert all(r.successful for r in sim.set_parameters(on))
    assert ros.spin_until(lambda: viewer.markers >= 3 and viewer.images >= 2, timeout=30)
    off = [Parameter("markers_every", value=0), Parameter("camera_every", value=0)]
    assert all(r.successful for r in sim.set_parameters(off))
    assert not sim.visuals
