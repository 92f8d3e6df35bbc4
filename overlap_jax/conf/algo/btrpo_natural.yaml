# @package _global_
# BTRPO with a natural step: max E[2 q A] s.t. H^2(old, new) <= max_h2, with H^2 ~ s^T F s / 8
# (the paper's section 2 expansion); the line search checks H^2 = 1 - BC, in closed form per state.
algo: btrpo_natural
max_h2: 0.0025
cg_damping: 0.1
