# @package _global_
# PPO objective - beta * D_js.
algo: ppo_js
beta: 1.0
