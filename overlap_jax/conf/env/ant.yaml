# @package _global_
# Brax ant (mjx backend by default). Layout matches brax PPO's tuned ant config.
defaults:
  - source/brax
  - _self_
env: {name: ant, backend: mjx}
num_envs: 4096
num_steps: 80       # brax: unroll 5 x (2048 x 32 / 4096) unrolls per env
epochs: 4
ent_coef: 0.01
reward_scale: 10.0
