# @package _global_
# Gymnasium InvertedPendulum-v5 (MuJoCo, stepped on the host: docs/envs.md): the task of the paper's MuJoCo
# table itself, where env=inverted_pendulum is Brax's MJX port. The Gymnasium source's layout (SB3's PPO
# defaults), 1M steps per seed.
defaults:
  - source/gymnasium
  - _self_
env: {name: inverted_pendulum_v5}
