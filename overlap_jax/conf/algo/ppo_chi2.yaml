# @package _global_
# PPO objective - beta * D_chi2.
algo: ppo_chi2
beta: 1.0
