# @package _global_
# Gymnasium's Walker2d-v5 (MuJoCo), the task of the paper's MuJoCo table itself (env=walker2d is Brax's
# MJX port), stepped on the host by envpool's C++ port of it (pip install 'overlap_jax[envpool]';
# docs/envs.md); env=gymnasium:Walker2d-v5 steps Gymnasium's own Python instead. The Gymnasium
# source's layout (SB3's PPO defaults), 1M steps per seed.
defaults:
  - source/envpool
  - _self_
env: {name: walker2d_v5}
