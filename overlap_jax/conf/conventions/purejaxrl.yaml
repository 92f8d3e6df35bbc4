# @package _global_
# PureJaxRL PPO's conventions (github.com/luchris429/purejaxrl, purejaxrl/ppo.py), for like-for-like
# comparisons with it: the critic's update clipped to +-0.2 around the rollout's value (PureJaxRL
# clips with its clip_eps, 0.2), a time limit ends the return as a termination does (gymnax 0.0.x's
# one done flag), no observation normalisation. Its other choices are this library's defaults
# (orthogonal gains sqrt 2 / 0.01 / 1, one Adam and one global-norm clip over actor and critic,
# advantages normalised per minibatch, the lr annealed per update). Measured (docs/conventions.md):
# at PureJaxRL's CartPole layout, vf_clip is what separates the two; at this library's CartPole
# layout it makes learning worse, so it is not a default.
vf_clip: 0.2
truncation: terminate
normalize_obs: false
