# @package _global_
# PPO objective - beta * D_kl.
algo: ppo_kl
beta: 1.0
