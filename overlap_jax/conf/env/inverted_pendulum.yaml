# @package _global_
# Brax inverted_pendulum (mjx backend by default).
defaults:
  - source/brax
  - _self_
env: {name: inverted_pendulum, backend: mjx}
total_steps: 2000000
num_steps: 80       # brax: unroll 5 x (1024 x 32 / 2048)
epochs: 4
ent_coef: 0.01
reward_scale: 10.0
