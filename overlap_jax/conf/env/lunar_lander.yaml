# @package _global_
# Gymnasium LunarLander-v3 (discrete, Box2D; stepped on the host: docs/envs.md). The paper's
# appendix task; it states no layout or budget.
defaults:
  - source/gymnasium
  - _self_
env: {name: lunar_lander}
