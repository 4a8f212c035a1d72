"""Walk: the sim in realtime and a policy, optionally the recorder and RViz.

    ros2 launch walker_ros walk.launch.py policy:=td3 record:=true bag:=run1 rviz:=true
    ros2 launch walker_ros walk.launch.py real_time_factor:=4 seed:=7 hardcore:=true

On hardcore:=true with no model argument, td3 runs its hardcore model (unless the params file
names one).

The launch ends when any of its nodes ends (a recorder refusing an existing bag, a policy
whose model does not load): the others are stopped, the error is on the console, and a node's
failure makes `ros2 launch` exit 1. With rviz:=true and no RViz installed, nothing starts.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from walker_ros.nodes.launching import NODE_ENV, ending, require_package, terrain_model

POLICIES = ["td3", "lstm", "qlearning", "mc", "ga", "dqn", "random"]
# Launch arguments that set a node parameter when given; empty: the params file's value.
OVERRIDES = {
    "real_time_factor": ("sim", float, "the sim's speed-up over 50 Hz"),
    "seed": ("sim", int, "the sim's terrain seed"),
    "hardcore": ("sim", bool, "BipedalWalkerHardcore-v3 terrain: true or false"),
    "model": (
        "policy",
        str,
        "the policy's model: a file, or a name its policy ships, the default first (td3's on"
        " hardcore:=true: hardcore) (td3: robust, nominal, hardcore, late; lstm, qlearning, mc,"
        " ga, dqn: nominal; random: none)",
    ),
    "use_sim_time": ("all", bool, "every node on the sim's /clock: true or false"),
}


def given(context, kind, name: str):
    """The launch argument `name` as a parameter value, None when not given."""
    text = LaunchConfiguration(name).perform(context).strip()
    if not text:
        return None
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"launch argument {name} must be true or false, got {text!r}")
        return text.lower() == "true"
    return kind(text)


def nodes(context):
    """The sim, the policy, (record:=true) the recorder and (rviz:=true) RViz, with the
    arguments given; each walker_ros node's exit ends the launch. Every check comes first."""
    rviz = IfCondition(LaunchConfiguration("rviz")).evaluate(context)
    if rviz:
        require_package("rviz2", "rviz:=true")
    params_file = LaunchConfiguration("params_file")
    namespace = LaunchConfiguration("namespace").perform(context)
    record = IfCondition(LaunchConfiguration("record")).evaluate(context)
    overrides = {"sim": {}, "policy": {}, "recorder": {}}
    for name, (node, kind, _) in OVERRIDES.items():
        value = given(context, kind, name)
        for target in overrides if node == "all" else [node]:
            if value is not None:
                overrides[target][name] = value
    # With record:=true the sim and the policy wait for the recorder to subscribe, so the bag
    # holds every step and every command from the first on, however long discovery takes.
    audience = {"wait_for_subscribers": ["recorder"]} if record else {}
    policy = LaunchConfiguration("policy").perform(context)
    if "model" not in overrides["policy"]:
        hardcore = overrides["sim"].get("hardcore", False)
        model = terrain_model(policy, hardcore, params_file.perform(context))
        if model is not None:
            overrides["policy"]["model"] = model
    # In a namespace the walker's TF goes there too: several walkers share frame names.
    tf = [("/tf", "tf"), ("/tf_static", "tf_static")] if namespace else []
    common = dict(
        package="walker_ros",
        namespace=namespace,
        output="screen",
        remappings=tf,
        additional_env=NODE_ENV,
    )
    launched = [
        Node(
            executable="sim",
            parameters=[params_file, overrides["sim"], audience],
            on_exit=ending("sim"),
            **common,
        ),
        Node(
            executable=f"{policy}_policy",
            parameters=[params_file, overrides["policy"], audience],
            on_exit=ending(f"{policy}_policy"),
            **common,
        ),
    ]
    if record:
        launched.append(
            Node(
                executable="recorder",
                parameters=[
                    params_file,
                    overrides["recorder"],
                    {"output": LaunchConfiguration("bag")},
                ],
                on_exit=ending("recorder"),
                **common,
            )
        )
    if rviz:
        share = FindPackageShare("walker_ros")
        launched.append(
            Node(
                package="rviz2",
                executable="rviz2",
                arguments=["-d", PathJoinSubstitution([share, "rviz", "walker.rviz"])],
            )
        )
    return launched


def generate_launch_description():
    share = FindPackageShare("walker_ros")
    arguments = [
        DeclareLaunchArgument(
            "policy",
            default_value="td3",
            choices=POLICIES,
            description="which policy node drives the walker",
        ),
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([share, "config", "walk.yaml"]),
            description="parameters of the sim, the policy and the recorder",
        ),
        DeclareLaunchArgument(
            "namespace", default_value="", description="the walker's namespace (e.g. /w1)"
        ),
        *[
            DeclareLaunchArgument(
                name,
                default_value="",
                description=f"{doc} (empty: the params file's, else the node's default)",
            )
            for name, (_, _, doc) in OVERRIDES.items()
        ],
        DeclareLaunchArgument(
            "record", default_value="false", description="record a bag with the recorder"
        ),
        DeclareLaunchArgument(
            "bag",
            default_value="",
            description="with record:=true, the bag's folder (empty: walker_ros_YYYYmmdd_HHMMSS"
            " in the working folder)",
        ),
        DeclareLaunchArgument(
            "rviz", default_value="false", description="open RViz with rviz/walker.rviz"
        ),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=nodes)])
