# @package _global_
# bsuite's MemoryChain (gymnax MemoryChain-bsuite, memory_length 5, one context bit): the bit is
# in the first observation only and the last of the 6 steps is rewarded +1 if the action repeats
# it, -1 if not. No feed-forward policy scores above 0 in expectation (its last observation says
# nothing of the bit); a recurrent core (network.core=gru) learns it: docs/recurrent.md.
defaults:
  - source/gymnax
  - _self_
env: {name: memory_chain}
total_steps: 50000
num_envs: 16
num_steps: 32
epochs: 4
minibatches: 4
lr: 1.0e-3
ent_coef: 0.01
