# @package _global_
# MuJoCo Playground DM Control HopperHop on MJX (impl=jax). Playground's tuned brax PPO layout.
defaults:
  - source/playground
  - _self_
env: {name: hopper_hop, backend: jax}
