# @package _global_
# BPPO objective - beta * D_kl.
algo: bppo_kl
beta: 1.0
