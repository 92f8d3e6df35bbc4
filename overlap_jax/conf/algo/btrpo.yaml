# @package _global_
# BTRPO: E[2 q A] - beta E[(1-q)^2] (Hellinger / Bhattacharyya penalty).
algo: btrpo
beta: 1.0
