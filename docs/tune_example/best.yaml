# walker-ros tune: the best of 4 trials (evaluation mean -53.6 at step 100000).
#   walker-ros trainer --ros-args --params-file runs/tune_example/best.yaml
trainer:
  ros__parameters:
    algorithm: td3
    recipe: fast
    hardcore: false
    actor_lr: 0.0003116369105360158
    batch_size: 64
    fall_reward: -9.668244019993189
    learning_starts: 10000
    output: runs/tune_example/best_run
