# A search over the fast TD3 recipe for `walker-ros tune` (docs/training.md, "Searching the
# recipe"): each trial a trainer run of total_steps env steps, evaluated every eval_interval
# steps on eval_episodes episodes; ASHA stops the trials behind at each rung (from grace_period
# steps on, keeping 1 in reduction_factor). `space` holds trainer parameters: a value, or
# loguniform / uniform / randint: [low, high], or choice: [a, b, ...].
#   walker-ros tune --space config/tune_td3.yaml --out runs/tune
recipe: fast
hardcore: false
total_steps: 100000
eval_interval: 10000
eval_episodes: 5
samples: 8
search_seed: 0
grace_period: 20000
reduction_factor: 2
space:
  actor_lr: {loguniform: [0.0003, 0.003]}
  batch_size: {choice: [64, 100, 256]}
  fall_reward: {uniform: [-30.0, -5.0]}
  learning_starts: 10000
