# @package _global_
# Brax humanoid (mjx backend by default). Layout matches brax PPO's tuned humanoid config.
defaults:
  - source/brax
  - _self_
env: {name: humanoid, backend: mjx}
# GAE over 10-step segments, recomputed by the current critic in every minibatch, as brax PPO does.
# On an H100 (2026-12-15, 3 seeds, 6.55M steps) this lifted the deterministic eval return from
# 768 +- 66 to 1203 +- 256 (benchmarks/history-2026-12-13-to-16.md, "brax.training's conventions as options").
# unroll_length=0 recompute_adv=false gives the one-GAE-per-rollout layout of the other envs.
unroll_length: 10
recompute_adv: true
reward_scale: 0.1
