# @package _global_
# Gymnasium HalfCheetah-v5 (MuJoCo, stepped on the host: docs/envs.md): the task of the paper's MuJoCo
# table itself, where env=halfcheetah is Brax's MJX port. The Gymnasium source's layout (SB3's PPO
# defaults), 1M steps per seed.
defaults:
  - source/gymnasium
  - _self_
env: {name: halfcheetah_v5}
