# @package _global_
# Brax halfcheetah (mjx backend by default).
env: {name: halfcheetah, backend: mjx}
total_steps: 50000000
num_envs: 2048
num_steps: 160      # brax: unroll 20 x (512 x 32 / 2048)
epochs: 8
minibatches: 32
lr: 3.0e-4
ent_coef: 0.001
gamma: 0.95
reward_scale: 1.0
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
