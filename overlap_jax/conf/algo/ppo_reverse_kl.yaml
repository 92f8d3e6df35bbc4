# @package _global_
# PPO objective - beta * D_reverse_kl.
algo: ppo_reverse_kl
beta: 1.0
