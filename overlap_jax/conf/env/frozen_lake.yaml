# @package _global_
# gymnax FrozenLake-v1 (4x4, slippery; one-hot observations).
defaults:
  - source/gymnax
  - _self_
env: {name: frozen_lake}
total_steps: 500000
normalize_obs: false
