# The hardcore TD3 recipe (docs/models.md, "td3_hardcore"; record in docs/td3_hardcore_run/):
# the shipped robust actor fine-tuned on BipedalWalkerHardcore-v3 (stumps, pits, stairs) with
# the classic recipe (400-300 nets, batch 100), critics first (critic_warmup), a slower actor
# (actor_lr 1e-4) and a fall costing -10 in training instead of -100. It checkpoints every
# 20k steps, so it trains across several runs: the same command resumes it.
#   walker-ros trainer --ros-args --params-file config/train_hardcore_td3.yaml
trainer:
  ros__parameters:
    algorithm: td3
    recipe: classic
    hardcore: true
    output: runs/td3_hardcore
    total_steps: 1500000
    seed: 0
    init_policy: robust
    command_history: 2
    critic_warmup: 20000
    actor_lr: 0.0001
    fall_reward: -10.0
    checkpoint_interval: 20000
    snapshot_interval: 50000  # kept for the selection (docs/models.md)
    eval_interval: 25000
    eval_episodes: 10
