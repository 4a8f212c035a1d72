# The late-robot TD3 (docs/models.md, "td3_late.pt"): the fast recipe (128-128 nets,
# layer-normalised critics, compiled updates) deciding every 4th 50 Hz step (action_repeat:
# a 12.5 Hz controller, so a 12.5 Hz robot is its nominal) with its last command in its input,
# trained under domain randomization over the next tier's ranges: up to 60 ms of command
# delay, motors at 60-130%, sensor noise to twice the robust recipe's (0.06 observation
# units), widened from nominal over the first 150k decisions. total_steps counts decisions
# (4 env steps each). It checkpoints every 25k decisions: the same command resumes.
#   walker-ros trainer --ros-args --params-file config/train_late_td3.yaml
trainer:
  ros__parameters:
    algorithm: td3
    recipe: fast
    output: runs/td3_late
    total_steps: 600000
    seed: 0
    action_repeat: 4
    command_history: 1
    curriculum_steps: 150000
    compile: true
    checkpoint_interval: 25000
    snapshot_interval: 25000  # kept for the selection (docs/models.md)
    eval_interval: 25000
    eval_episodes: 10
    perturb:
      noise:
        hull_angle: [0.0, 0.06]
        hull_angular_velocity: [0.0, 1.5]
        hull_velocity: [0.0, 0.5]
        joint_position: [0.0, 0.06]
        joint_velocity: [0.0, 0.24]
        lidar: [0.0, 0.32]
      effort_noise: [0.0, 10.0]
      command_delay: [0, 3]
      command_drop: [0.0, 0.3]
      command_late: [0.0, 0.25]
      motor_strength: [0.6, 1.3]
      push_impulse: [0.0, 10.0]
      push_interval: 2.0
