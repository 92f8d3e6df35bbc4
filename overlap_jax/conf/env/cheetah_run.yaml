# @package _global_
# MuJoCo Playground DM Control CheetahRun on MJX (impl=jax). Playground's tuned brax PPO layout.
defaults:
  - source/playground
  - _self_
env: {name: cheetah_run, backend: jax}
