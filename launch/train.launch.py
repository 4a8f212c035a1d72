"""Train over ROS: N lockstep sims, each in its own namespace (/w1, /w2, ...), and the trainer
stepping them together like a vector env.

    ros2 launch walker_ros train.launch.py sims:=2 output:=runs/td3_ros total_steps:=200000

The launch ends when the trainer does (total_steps reached, or a sim lost: it writes its
checkpoint first) or when a sim does (the trainer then stops with its checkpoint). Ctrl-C
writes the checkpoint too; the same output resumes the run. A node's failure (a trainer that
lost a sim) makes `ros2 launch` exit 1.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from walker_ros.nodes.launching import NODE_ENV, ending


def sims_and_trainer(context):
    params_file = LaunchConfiguration("params_file")
    count = int(LaunchConfiguration("sims").perform(context))
    seed = int(LaunchConfiguration("seed").perform(context))
    namespaces = [f"/w{i}" for i in range(1, count + 1)]
    shared = {}
    hardcore = LaunchConfiguration("hardcore").perform(context).strip().lower()
    if hardcore:
        if hardcore not in ("true", "false"):
            raise ValueError(f"launch argument hardcore must be true or false, got {hardcore!r}")
        shared["hardcore"] = hardcore == "true"
    # Each sim keeps its TF in its namespace: the walkers' frames have the same names.
    nodes = [
        Node(
            package="walker_ros",
            executable="sim",
            namespace=namespace,
            parameters=[params_file, shared, {"seed": seed + i}],  # a terrain sequence of its own
            remappings=[("/tf", "tf"), ("/tf_static", "tf_static")],
            output="screen",
            additional_env=NODE_ENV,
            on_exit=ending(f"{namespace}/sim"),
        )
        for i, namespace in enumerate(namespaces, start=1)
    ]
    trainer = {"namespaces": namespaces, "output": LaunchConfiguration("output"), "seed": seed}
    total_steps = LaunchConfiguration("total_steps").perform(context).strip()
    if total_steps:
        trainer["total_steps"] = int(total_steps)
    nodes.append(
        Node(
            package="walker_ros",
            executable="trainer",
            parameters=[params_file, shared, trainer],
            output="screen",
            additional_env=NODE_ENV,
            on_exit=ending("trainer"),
        )
    )
    return nodes


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("sims", default_value="2", description="how many sims"),
            DeclareLaunchArgument(
                "params_file",
                default_value=PathJoinSubstitution(
                    [FindPackageShare("walker_ros"), "config", "train_ros.yaml"]
                ),
                description="parameters of the sims and the trainer",
            ),
            DeclareLaunchArgument(
                "output", default_value="runs/td3_ros", description="the trainer's output folder"
            ),
            DeclareLaunchArgument(
                "seed",
                default_value="0",
                description="the trainer's seed; sim i gets seed + i",
            ),
            DeclareLaunchArgument(
                "hardcore",
                default_value="",
                description="BipedalWalkerHardcore-v3 for the sims and the trainer's evaluations:"
                " true or false (empty: the params file's)",
            ),
            DeclareLaunchArgument(
                "total_steps",
                default_value="",
                description="env steps to train in all (empty: the params file's)",
            ),
            OpaqueFunction(function=sims_and_trainer),
        ]
    )
