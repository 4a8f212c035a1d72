# The second stage of the shipped ga.npz (docs/models.md, "ga.npz"): OpenAI-ES from the genetic
# algorithm's best network (config/train_ga.yaml's runs/ga/best.npz). The GA had found a slow,
# steady gait and stopped improving; mirrored perturbations of 0.02 and Adam steps of 0.01 on the
# centre then speed it up. Same population, terrain and fitness as the first stage.
#   walker-ros trainer --ros-args --params-file config/train_ga_es.yaml
trainer:
  ros__parameters:
    algorithm: ga
    output: runs/ga_es
    seed: 0
    jobs: 2
    eval_episodes: 10
    ga:
      method: es
      init_policy: runs/ga/best.npz
      population: 64
      mutation_scale: 0.02
      learning_rate: 0.01
      episodes: 1
      generations: 274  # where the shipped model's run was stopped: ga.npz is its centre then
      stall_steps: 150
      hidden: [40, 40]
      eval_interval: 10
