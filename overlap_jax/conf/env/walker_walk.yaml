# @package _global_
# MuJoCo Playground DM Control WalkerWalk on MJX (impl=jax). Playground's tuned brax PPO layout.
defaults:
  - source/playground
  - _self_
env: {name: walker_walk, backend: jax}
