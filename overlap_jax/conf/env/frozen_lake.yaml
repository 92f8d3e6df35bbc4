# @package _global_
# gymnax FrozenLake-v1 (4x4, slippery; one-hot observations).
env: {name: frozen_lake}
total_steps: 500000
num_envs: 16
num_steps: 128
epochs: 4
minibatches: 4
lr: 2.5e-4
ent_coef: 0.01
gamma: 0.99
normalize_obs: false
