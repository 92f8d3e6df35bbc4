# @package _global_
# Brax walker2d (mjx backend by default).
defaults:
  - source/brax
  - _self_
env: {name: walker2d, backend: mjx}
total_steps: 7864320
