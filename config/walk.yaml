# Walking in realtime with RViz or Foxglove watching (launch/walk.launch.py's default):
#   ros2 launch walker_ros walk.launch.py policy:=td3 rviz:=true
#   walker-ros sim --ros-args --params-file config/walk.yaml
/**/sim:  # any namespace (launch namespace:=/w1)
  ros__parameters:
    mode: realtime
    real_time_factor: 1.0
    markers_every: 5  # the scene at 10 Hz
    publish_joint_tf: true  # false where a robot_state_publisher computes the legs
/**/recorder:
  ros__parameters:
    storage: mcap  # the format Foxglove decodes fully
    compression: zstd
