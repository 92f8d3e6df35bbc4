# @package _global_
# The paper's first-order 'TRPO' baseline: E[r A] - beta KL(old||new).
algo: trpo_kl
beta: 1.0
