# @package _global_
# MuJoCo Playground DM Control CartpoleSwingup on MJX (impl=jax). Playground's tuned brax PPO layout.
defaults:
  - source/playground
  - _self_
env: {name: cartpole_swingup, backend: jax}
