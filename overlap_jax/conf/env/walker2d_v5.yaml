# @package _global_
# Gymnasium Walker2d-v5 (MuJoCo, stepped on the host: docs/envs.md): the task of the paper's MuJoCo
# table itself, where env=walker2d is Brax's MJX port. The Gymnasium source's layout (SB3's PPO
# defaults), 1M steps per seed.
defaults:
  - source/gymnasium
  - _self_
env: {name: walker2d_v5}
