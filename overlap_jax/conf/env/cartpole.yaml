# @package _global_
# gymnax CartPole-v1 (discrete). Short-horizon GAE (gamma 0.98, lambda 0.8) and 20 full-batch
# epochs at lr 1e-3 (annealed), as in rl-zoo's tuned CartPole PPO. Measured here: ppo and bppo
# both at 500 on 8/8 seeds after 2e5 steps (and already at 1e5). The PureJaxRL layout (4 envs x
# 128 steps, 4 epochs, lr 2.5e-4, 5e5 steps) left 2-3 of 8 seeds below 300, and 16 envs x 64
# steps x 10 epochs left one bppo seed at 123.
defaults:
  - source/gymnax
  - _self_
env: {name: cartpole}
total_steps: 200000
num_envs: 8
num_steps: 32
epochs: 20
minibatches: 1
lr: 1.0e-3
gamma: 0.98
gae_lambda: 0.8
