# @package _global_
# Defaults of every MuJoCo Playground env (env=playground:<Name>, MJX: backend jax); the named DM
# Control envs (cheetah_run.yaml, ...) refine them. Playground's tuned brax PPO layout for the
# DM Control suite: 2048 envs x 480 steps (unroll 30 x 16 unrolls per env), 16 epochs of 32
# minibatches.
env: {backend: jax}
total_steps: 60000000
num_envs: 2048
num_steps: 480
epochs: 16
minibatches: 32
lr: 1.0e-3
ent_coef: 0.01
gamma: 0.995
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
