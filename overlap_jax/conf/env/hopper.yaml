# @package _global_
# Brax hopper (mjx backend by default).
defaults:
  - source/brax
  - _self_
env: {name: hopper, backend: mjx}
total_steps: 6553600
