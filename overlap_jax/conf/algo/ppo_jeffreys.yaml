# @package _global_
# PPO objective - beta * D_jeffreys.
algo: ppo_jeffreys
beta: 1.0
