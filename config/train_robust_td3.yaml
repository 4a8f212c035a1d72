# The robust TD3 recipe (docs/models.md, "td3_robust"): the classic recipe (td3.pt's: 400-300
# nets, batch 100) with the last two commands in the actor's input, trained under domain
# randomization over the robustness suite's ranges, widened from nominal to full over the
# first 400k steps (curriculum_steps). Noise ranges are 0..0.03 observation units per
# sensor, in each message's units.
#   walker-ros trainer --ros-args --params-file config/train_robust_td3.yaml
trainer:
  ros__parameters:
    algorithm: td3
    recipe: classic
    output: runs/td3_robust
    total_steps: 700000
    seed: 0
    command_history: 2
    curriculum_steps: 400000
    learning_starts: 10000
    checkpoint_interval: 20000
    snapshot_interval: 20000  # kept for tools/select_robust.py
    eval_interval: 20000
    eval_episodes: 10
    perturb:
      noise:
        hull_angle: [0.0, 0.03]
        hull_angular_velocity: [0.0, 0.75]
        hull_velocity: [0.0, 0.25]
        joint_position: [0.0, 0.03]
        joint_velocity: [0.0, 0.12]
        lidar: [0.0, 0.16]
      effort_noise: [0.0, 10.0]
      command_delay: [0, 2]
      command_drop: [0.0, 0.3]
      command_late: [0.0, 0.25]
      motor_strength: [0.7, 1.3]
      control_period: [1, 2]
      push_impulse: [0.0, 10.0]
      push_interval: 2.0
