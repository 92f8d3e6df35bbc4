# @package _global_
# This library's own conventions: GAE once per rollout with the rollout critic, the update on
# the rollout's observation normalisation, orthogonal init, Adam eps 1e-5 (see conventions/brax.yaml).
