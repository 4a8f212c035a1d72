"""Learning, no ROS: the learners (TD3 in plain torch, tabular Q-learning and Monte Carlo), the
training loops, experience collection and the named recipes."""
