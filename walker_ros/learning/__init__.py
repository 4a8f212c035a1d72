"""Learning, no ROS: a folder per learner (td3, tabular, evolution, dqn), each its algorithm and
its training loop, and common/ for what they share."""
