trainer:
  ros__parameters:
    algorithm: td3
    recipe: classic
    output: /work/runs/finetune_c
    total_steps: 100000
    seed: 0
    command_history: 2
    init_policy: robust
    critic_warmup: 20000
    anchor: 0.4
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
      command_late: [0.0, 0.25]
      motor_strength: [0.7, 1.3]
      control_period: [1, 2]
      push_impulse: [0.0, 10.0]
      push_interval: 2.0
