# @package _global_
# Gymnasium's HalfCheetah-v5 (MuJoCo), the task of the paper's MuJoCo table itself (env=halfcheetah is Brax's
# MJX port), stepped on the host by envpool's C++ port of it (pip install 'overlap_jax[envpool]';
# docs/envs.md); env=gymnasium:HalfCheetah-v5 steps Gymnasium's own Python instead. The Gymnasium
# source's layout (SB3's PPO defaults), 1M steps per seed.
defaults:
  - source/envpool
  - _self_
env: {name: halfcheetah_v5}
