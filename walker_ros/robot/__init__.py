"""The simulated robot, no ROS: Gymnasium's env and what its sensors see, the real-robot
conditions, the robot model (URDF, TF), markers and pictures."""
