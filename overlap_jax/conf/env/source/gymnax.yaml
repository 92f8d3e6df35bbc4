# @package _global_
# Defaults of every gymnax env (env=gymnax:<id>, e.g. gymnax:Pendulum-v1, gymnax:Breakout-MinAtar);
# the named gymnax envs (cartpole.yaml, ...) refine them. PureJaxRL's classic-control layout
# with more envs: 16 envs x 128 steps, 4 epochs of 4 minibatches.
total_steps: 1000000
num_envs: 16
num_steps: 128
epochs: 4
minibatches: 4
lr: 2.5e-4
ent_coef: 0.01
gamma: 0.99
