# @package _global_
# Brax inverted_pendulum (mjx backend by default).
env: {name: inverted_pendulum, backend: mjx}
total_steps: 2000000
num_envs: 2048
num_steps: 80       # brax: unroll 5 x (1024 x 32 / 2048)
epochs: 4
minibatches: 32
lr: 3.0e-4
ent_coef: 0.01
gamma: 0.97
reward_scale: 10.0
network:
  policy_hidden: [32, 32, 32, 32]
  value_hidden: [256, 256, 256, 256, 256]
  activation: silu
  std_type: state
  init_std: 0.7
  squash: tanh
normalize_obs: true
anneal_lr: false
clip_eps: 0.3
max_grad_norm: 1.0
gae_lambda: 0.95
