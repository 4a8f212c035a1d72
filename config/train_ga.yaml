# The genetic algorithm's recipe, first of the shipped ga.npz's two stages (docs/models.md,
# "ga.npz"): the seed paper's proposal, a population of 64 tanh networks (24-40-40-4) of which
# the 8 fittest are kept each generation and the other 56 are mutants of them (Gaussian noise
# of 0.05 on every weight and bias). Every candidate plays the same terrain, new each
# generation; a fitness episode ends after 150 steps (3 s) without 0.5 m of progress. Fitness
# runs on a local Ray with one task per candidate (jobs), or on a cluster given its head's
# address. The second stage, config/train_ga_es.yaml, starts from this run's best.npz.
#   walker-ros trainer --ros-args --params-file config/train_ga.yaml
trainer:
  ros__parameters:
    algorithm: ga
    output: runs/ga
    seed: 0
    jobs: 2
    eval_episodes: 10
    ga:
      method: ga
      population: 64
      elite: 8
      mutation_scale: 0.05
      episodes: 1
      generations: 217  # where the shipped model's run stopped: its best.npz is generation 129's
      stall_steps: 150
      hidden: [40, 40]
      eval_interval: 10
