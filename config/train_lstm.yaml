# TD3 with memory on the normal terrain (docs/training.md, "TD3 with memory"): the fast
# recipe's nets (128-128, layer-normalised critics, batch 100, a fall costing -10 in training)
# with an LSTM of 64 units over the last 6 decisions, each decision held for 2 env steps
# (action_repeat), compiled updates. total_steps counts decisions (2 env steps each). It
# checkpoints every 20k decisions: the same command resumes it.
#   walker-ros trainer --ros-args --params-file config/train_lstm.yaml
trainer:
  ros__parameters:
    algorithm: lstm
    recipe: fast
    output: runs/lstm
    total_steps: 500000
    seed: 0
    action_repeat: 2
    lstm.memory: 6
    lstm.units: 64
    compile: true
    checkpoint_interval: 20000
    snapshot_interval: 20000  # kept for the selection
    eval_interval: 20000
    eval_episodes: 10
