# @package _global_
# Gymnasium BipedalWalker-v3 (4-d continuous, Box2D; stepped on the host: docs/envs.md), the
# paper's appendix task; it states no layout or budget. Time limit 1600 steps (the env's own).
defaults:
  - source/gymnasium
  - _self_
env: {name: bipedal_walker}
