# @package _global_
# Gymnasium LunarLanderContinuous-v3 (2-d continuous, Box2D; stepped on the host: docs/envs.md).
defaults:
  - source/gymnasium
  - _self_
env: {name: lunar_lander_continuous}
