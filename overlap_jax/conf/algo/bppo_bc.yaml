# @package _global_
# BPPO objective - beta * D_bc.
algo: bppo_bc
beta: 1.0
