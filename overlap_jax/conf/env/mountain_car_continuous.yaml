# @package _global_
# gymnax MountainCarContinuous-v0 (1-D continuous). Exploration-limited: the paper needs ent_coef=0.01.
defaults:
  - source/gymnax
  - _self_
env: {name: mountain_car_continuous}
num_envs: 32
num_steps: 256
minibatches: 32
lr: 3.0e-4
gae_lambda: 0.95
network: {squash: clip, std_type: param, init_std: 1.0}
