# @package _global_
# BTRPO with adaptive beta: E[2 q A] - beta E[(1-q)^2], beta doubled / halved each update to keep
# the measured penalty E[(1-q)^2] = 2 H^2 near beta_target.
algo: btrpo_adaptive
adaptive_beta: true
beta: 1.0
beta_target: 0.005
