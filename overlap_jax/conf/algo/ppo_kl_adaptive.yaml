# @package _global_
# PPO-KL with adaptive beta (Schulman et al. 2017, section 4): beta doubled / halved each update
# to keep the measured KL(old||new) estimate near beta_target.
algo: ppo_kl_adaptive
adaptive_beta: true
beta: 1.0
beta_target: 0.01
