# The branching DQN's recipe (docs/training.md, "A DQN"): 25 torque levels per joint, one dueling
# head per joint over a 256-256 trunk, double-Q targets, one update every 8 env steps, epsilon
# from 1 to 0.05 over the first 200k steps, a training-only fall reward of -10.
#   walker-ros trainer --ros-args --params-file config/train_dqn.yaml
trainer:
  ros__parameters:
    algorithm: dqn
    output: runs/dqn
    seed: 0
    total_steps: 2000000
    buffer_size: 500000
    learning_starts: 10000
    fall_reward: -10.0
    checkpoint_interval: 50000
    snapshot_interval: 50000  # kept for model selection
    eval_interval: 50000
    eval_episodes: 10
    dqn:
      bins: 25
      hidden: [256, 256]
      dueling: true
      double: true
      learning_rate: 0.0003
      batch_size: 128
      update_every: 8
      epsilon_steps: 200000
