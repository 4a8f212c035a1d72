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

# What each does, in one line: `walker-ros --help` and each executable's `--help`.
SUMMARIES = {
    "sim": "Gymnasium's BipedalWalker as a robot: publishes its sensors and /clock after each "
    "physics step, takes effort commands",
    "random_policy": "uniformly random efforts, one command per observation",
    "td3_policy": "the TD3 walker, one command per observation",
    "lstm_policy": "the TD3 walker with an LSTM memory",
    "qlearning_policy": "the tabular Q-learning walker",
    "mc_policy": "the tabular Monte Carlo walker",
    "ga_policy": "the genetic algorithm's network",
    "dqn_policy": "the DQN walker (discrete efforts)",
    "trainer": "learns a policy (TD3, LSTM, DQN, GA/ES, tabular) in process or over ROS",
    "recorder": "records the walker's topics to a rosbag2 bag (MCAP or sqlite3)",
}
