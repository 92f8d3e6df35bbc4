# @package _global_
# Brax humanoid (mjx backend by default). Layout matches brax PPO's tuned humanoid config.
env: {name: humanoid, backend: mjx}
total_steps: 50000000
num_envs: 2048
num_steps: 160      # brax: unroll 10 x (1024 x 32 / 2048)
# GAE over 10-step segments, recomputed by the current critic in every minibatch, as brax PPO does.
# On an H100 (2026-12-15, 3 seeds, 6.55M steps) this lifted the deterministic eval return from
# 768 +- 66 to 1203 +- 256 (BENCHMARKS.md, "brax.training's conventions as options").
# unroll_length=0 recompute_adv=false gives the one-GAE-per-rollout layout of the other envs.
unroll_length: 10
recompute_adv: true
epochs: 8
minibatches: 32
lr: 3.0e-4
ent_coef: 0.001
gamma: 0.97
reward_scale: 0.1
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
