# @package _global_
# The layout of a registered env source without its own conf/env/source/<source>.yaml (a plug-in
# source: docs/envs.md): config.yaml's defaults, unchanged.
