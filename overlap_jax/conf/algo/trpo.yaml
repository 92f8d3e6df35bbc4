# @package _global_
# TRPO (Schulman et al. 2015): max E[r A] s.t. mean KL(old||new) <= max_kl; a conjugate-gradient
# natural step and a backtracking line search for the actor, the critic by its own Adam
# (epochs x minibatches).
algo: trpo
max_kl: 0.01
cg_damping: 0.1
