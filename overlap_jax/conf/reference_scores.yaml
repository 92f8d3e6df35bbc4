# Reference returns for normalised scores: (return - min) / (max - min), per env.
#   min: a uniformly random policy, measured with this package's adapters and time limits by
#        `python experiments/random_scores.py ENV --episodes N` (seed 0; N below).
#   max: a cited reference (the env's largest possible return, or a published score).
# An env whose min or max is null is left out of the normalised aggregates (the report says so).
# Used by `python -m overlap_jax.report` (override with --reference FILE).
envs:
  cartpole:
    min: 21.64
    min_source: "random policy, 1000 episodes (experiments/random_scores.py)"
    max: 500
    max_source: "largest return: +1 per step, 500-step time limit (Gymnasium CartPole-v1 docs)"
  mountain_car_continuous:
    min: -33.13
    min_source: "random policy, 1000 episodes (experiments/random_scores.py)"
    max: 100
    max_source: "upper bound: +100 at the goal minus 0.1 a^2 per step (Gymnasium MountainCarContinuous-v0 docs)"
  frozen_lake:
    min: 0.011
    min_source: "random policy, 1000 episodes (experiments/random_scores.py)"
    max: 1
    max_source: "largest return: reward 1 only on reaching the goal (Gymnasium FrozenLake-v1 docs)"
