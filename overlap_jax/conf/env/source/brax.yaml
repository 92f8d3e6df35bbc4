# @package _global_
# Defaults of every Brax env (env=brax:<name>); the named Brax envs (ant.yaml, ...) refine them.
# brax.training's PPO layout for its MuJoCo-style tasks: 2048 envs x 160 steps (unroll 20 x 8
# unrolls per env), 8 epochs of 32 minibatches, small tanh-squashed policy, large critic.
total_steps: 50000000
num_envs: 2048
num_steps: 160
epochs: 8
minibatches: 32
lr: 3.0e-4
ent_coef: 0.001
gamma: 0.97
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
