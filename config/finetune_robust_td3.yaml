# Fine-tuning the shipped robust TD3 (docs/models.md, "td3_robust") for what it still falls
# to: pushes (7.5 N*s: 7-8% falls) and late answers over ROS on a loaded machine. The run
# starts from td3_robust.pt's actor (init_policy), collects with it from the first step,
# trains only the critics for the first 20k updates, then both at a lower actor learning
# rate, under the recipe's ranges plus late commands and harder pushes, from the start.
#   walker-ros trainer --ros-args --params-file config/finetune_robust_td3.yaml
#   python tools/select_robust.py runs/td3_robust_finetune/snapshots --episodes 30
trainer:
  ros__parameters:
    algorithm: td3
    recipe: classic
    output: runs/td3_robust_finetune
    total_steps: 150000
    seed: 0
    command_history: 2
    init_policy: robust
    critic_warmup: 20000
    actor_lr: 0.0003
    learning_starts: 10000
    checkpoint_interval: 10000
    snapshot_interval: 10000
    eval_interval: 10000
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
      command_late: [0.0, 0.3]
      motor_strength: [0.7, 1.3]
      control_period: [1, 2]
      push_impulse: [0.0, 11.0]
      push_interval: 2.0
