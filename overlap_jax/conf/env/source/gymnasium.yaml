# @package _global_
# Defaults of every Gymnasium env (env=gymnasium:<id>, stepped on the host through the bridge:
# docs/envs.md); the named ones (lunar_lander.yaml, bipedal_walker.yaml, humanoid_v5.yaml, ...)
# refine them. Stable-Baselines3's PPO defaults as a layout: a 2048-step batch (8 envs x 256),
# 10 epochs of 32 minibatches (64 samples), lr 3e-4, gamma 0.99, lambda 0.95.
total_steps: 1000000
num_envs: 8
num_steps: 256
epochs: 10
minibatches: 32
lr: 3.0e-4
ent_coef: 0.0
gamma: 0.99
gae_lambda: 0.95
clip_eps: 0.2
max_grad_norm: 0.5
normalize_obs: true
