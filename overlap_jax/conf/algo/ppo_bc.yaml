# @package _global_
# PPO objective - beta * D_bc.
algo: ppo_bc
beta: 1.0
