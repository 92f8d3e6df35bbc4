# @package _global_
# MuJoCo Playground DM Control HumanoidWalk on MJX (impl=jax). Playground's tuned brax PPO layout.
defaults:
  - source/playground
  - _self_
env: {name: humanoid_walk, backend: jax}
