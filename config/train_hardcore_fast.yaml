# The hardcore walker from scratch (docs/models.md, "td3_hardcore.pt"): the fast recipe
# (128-128 nets, layer-normalised critics, compiled updates) with the levers of the best
# published hardcore walkers: each decision held for 3 env steps (action_repeat), training
# rewards x5 and no fall penalty (Tianshou's SAC recipe), and a replay buffer of 1M
# decisions. total_steps counts decisions: 3.4M of them are about 10M env steps. It
# checkpoints every 50k decisions, so it trains across several runs: the same command resumes.
# The shipped td3_hardcore.pt is its Polyak target at 2.9M decisions (147 min on 2 cores),
# deployed deciding every 2nd step (tools/decide_every.py).
#   walker-ros trainer --ros-args --params-file config/train_hardcore_fast.yaml
trainer:
  ros__parameters:
    algorithm: td3
    recipe: fast
    hardcore: true
    output: runs/td3_hardcore_fast
    total_steps: 3400000
    seed: 0
    action_repeat: 3
    reward_scale: 5.0
    fall_reward: 0.0
    buffer_size: 1000000
    compile: true
    checkpoint_interval: 50000
    snapshot_interval: 50000  # kept for the selection (docs/models.md)
    eval_interval: 50000
    eval_episodes: 10
