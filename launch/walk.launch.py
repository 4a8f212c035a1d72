"""Walk: the sim in realtime and a policy, optionally the recorder and RViz.

ros2 launch walker_ros walk.launch.py policy:=td3 record:=true bag:=run1 rviz:=true
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def sim_and_policy(context):
    """With record:=true both wait for the recorder to subscribe (`wait_for_subscribers`): the
    sim's first observation and the policy's first command, so the bag holds every step and
    every command from the first on, however long discovery takes."""
    parameters = [LaunchConfiguration("params_file")]
    if IfCondition(LaunchConfiguration("record")).evaluate(context):
        parameters.append({"wait_for_subscribers": ["recorder"]})
    policy = [LaunchConfiguration("policy"), "_policy"]
    return [
        Node(package="walker_ros", executable="sim", parameters=parameters),
        Node(package="walker_ros", executable=policy, parameters=parameters),
    ]


def generate_launch_description():
    share = FindPackageShare("walker_ros")
    params_file = LaunchConfiguration("params_file")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "policy",
                default_value="td3",
                choices=["td3", "qlearning", "mc", "random"],
                description="which policy node drives the walker",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value=PathJoinSubstitution([share, "config", "walk.yaml"]),
                description="parameters of the sim, the policy and the recorder",
            ),
            DeclareLaunchArgument(
                "record", default_value="false", description="record a bag with the recorder"
            ),
            DeclareLaunchArgument(
                "bag", default_value="", description="the bag's folder (default: a dated name)"
            ),
            DeclareLaunchArgument(
                "rviz", default_value="false", description="open RViz with rviz/walker.rviz"
            ),
            OpaqueFunction(function=sim_and_policy),
            Node(
                package="walker_ros",
                executable="recorder",
                parameters=[params_file, {"output": LaunchConfiguration("bag")}],
                condition=IfCondition(LaunchConfiguration("record")),
            ),
            Node(
                package="rviz2",
                executable="rviz2",
                arguments=["-d", PathJoinSubstitution([share, "rviz", "walker.rviz"])],
                condition=IfCondition(LaunchConfiguration("rviz")),
            ),
        ]
    )
