"""Train over ROS: N lockstep sims, each in its own namespace (/w1, /w2, ...), and the trainer
stepping them together like a vector env.

    ros2 launch walker_ros train.launch.py sims:=2 output:=runs/td3_ros
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def sims_and_trainer(context):
    params_file = LaunchConfiguration("params_file")
    count = int(LaunchConfiguration("sims").perform(context))
    namespaces = [f"/w{i}" for i in range(1, count + 1)]
    # Each sim keeps its TF in its namespace: the walkers' frames have the same names.
    nodes = [
        Node(
            package="walker_ros",
            executable="sim",
            namespace=namespace,
            parameters=[params_file, {"seed": seed}],  # a terrain sequence of its own
            remappings=[("/tf", "tf")],
        )
        for seed, namespace in enumerate(namespaces, start=1)
    ]
    trainer_parameters = {"namespaces": namespaces, "output": LaunchConfiguration("output")}
    nodes.append(
        Node(
            package="walker_ros",
            executable="trainer",
            parameters=[params_file, trainer_parameters],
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
            OpaqueFunction(function=sims_and_trainer),
        ]
    )
