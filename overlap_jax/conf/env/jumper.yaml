# @package _global_
# Procgen Jumper (easy mode, 200 training levels, evaluation on the full level distribution: unseen
# levels), the paper's Procgen table's task; stepped on the host (docs/envs.md). The layout is the
# Procgen source's (Cobbe et al. 2020's PPO), the paper states none.
defaults:
  - source/procgen
  - _self_
env: {name: jumper}
