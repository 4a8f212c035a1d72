"""Every executable: `ros2 run walker_ros <name>`, `walker-ros <name>` and a console script.

No imports here: setup.py reads this file before the package's dependencies exist.
"""

EXECUTABLES = {
    "sim": "walker_ros.nodes.sim:main",
    "random_policy": "walker_ros.nodes.policy:random_main",
    "td3_policy": "walker_ros.nodes.policy:td3_main",
    "lstm_policy": "walker_ros.nodes.policy:lstm_main",
    "qlearning_policy": "walker_ros.nodes.policy:qlearning_main",
    "mc_policy": "walker_ros.nodes.policy:mc_main",
    "ga_policy": "walker_ros.nodes.policy:ga_main",
    "dqn_policy": "walker_ros.nodes.policy:dqn_main",
    "trainer": "walker_ros.nodes.trainer:main",
    "recorder": "walker_ros.nodes.recorder:main",
}
