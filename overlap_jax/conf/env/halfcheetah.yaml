# @package _global_
# Brax halfcheetah (mjx backend by default).
defaults:
  - source/brax
  - _self_
env: {name: halfcheetah, backend: mjx}
gamma: 0.95
