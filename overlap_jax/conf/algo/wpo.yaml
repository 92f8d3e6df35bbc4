# @package _global_
# PPO objective - beta W2^2(pi_old, pi_theta), closed form for diagonal Gaussians (continuous only).
algo: wpo
beta: 1.0
