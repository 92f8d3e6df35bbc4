# @package _global_
# Defaults of every envpool env (env=envpool:<id>, e.g. envpool:Hopper-v5: envpool's C++ ports of
# Gymnasium's tasks, stepped on the host through the bridge: docs/envs.md). The Gymnasium
# source's layout (SB3's PPO defaults), so env=envpool:Hopper-v5 and
# env=hopper_v5 (whose YAML defaults to this one) train alike.
defaults:
  - /env/source/gymnasium  # absolute: env/<name>_v5.yaml has this file as a default too
  - _self_
