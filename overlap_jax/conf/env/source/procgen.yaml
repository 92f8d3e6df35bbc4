# @package _global_
# Defaults of every Procgen game (env=procgen:<game>, stepped on the host: docs/envs.md).
# Cobbe et al. 2020's PPO layout for Procgen (their Table 2, easy mode): 64 envs x 256 steps,
# 3 epochs of 8 minibatches, lr 5e-4 (no annealing), gamma 0.999, lambda 0.95, clip 0.2, entropy
# 0.01, 25M env steps. The IMPALA CNN is the torso (network.torso null picks it for 64x64 frames)
# and the heads are linear on its 256 features, as theirs; unlike theirs, actor and critic each
# have their own CNN (docs/envs.md). Their reward normalisation is not used here.
total_steps: 25000000
num_envs: 64
num_steps: 256
epochs: 3
minibatches: 8
lr: 5.0e-4
anneal_lr: false
ent_coef: 0.01
gamma: 0.999
gae_lambda: 0.95
clip_eps: 0.2
max_grad_norm: 0.5
network:
  policy_hidden: []
  value_hidden: []
  activation: relu
