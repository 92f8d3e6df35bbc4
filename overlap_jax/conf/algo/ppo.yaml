# @package _global_
# PPO: E[min(r A, clip(r, 1-eps, 1+eps) A)].
algo: ppo
