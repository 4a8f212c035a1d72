# Training over ROS from lockstep sims in namespaces (launch/train.launch.py's default):
#   ros2 launch walker_ros train.launch.py sims:=2
#   walker-ros sim --ros-args --params-file config/train_ros.yaml -r __ns:=/w1 -p seed:=1 &
#   walker-ros sim --ros-args --params-file config/train_ros.yaml -r __ns:=/w2 -p seed:=2 &
#   walker-ros trainer --ros-args --params-file config/train_ros.yaml
/**/sim:
  ros__parameters:
    mode: lockstep
    publish_clock: false  # several sims share the domain: none of them owns /clock
trainer:
  ros__parameters:
    algorithm: td3
    source: ros
    namespaces: ["/w1", "/w2"]
    total_steps: 500000
    output: runs/td3_ros
