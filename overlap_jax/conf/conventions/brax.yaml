# @package _global_
# brax.training PPO's conventions (brax 0.14.2, agents/ppo/{train,losses}.py), for like-for-like
# comparisons with it: GAE over 10-step segments, recomputed in every minibatch with the current
# critic; the observation statistics absorb the batch before the SGD; lecun_uniform init for
# every layer; Adam eps 1e-8. Applied after env/ and algo/, so these keys win over an env's YAML
# (a command-line key=value still wins over both).
unroll_length: 10
recompute_adv: true
obs_norm_update: before
network:
  init: lecun_uniform
adam_eps: 1.0e-8
