# @package _global_
# gymnax CartPole-v1 (discrete). PureJaxRL-like layout; learns to ~500 in 5e5 steps.
env: {name: cartpole}
total_steps: 500000
num_envs: 4
num_steps: 128
epochs: 4
minibatches: 4
lr: 2.5e-4
ent_coef: 0.01
gamma: 0.99
gae_lambda: 0.95
