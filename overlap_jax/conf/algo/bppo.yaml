# @package _global_
# BPPO: E[2 min(q A, clip(q, 1-eps, 1+eps) A)], q = sqrt(r).
algo: bppo
