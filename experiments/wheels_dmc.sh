#!/usr/bin/env bash
# Assemble .whl_dmc/ (git-ignored) for a DM Control device call: the wheels of .whl/
# (../shared/device/fetch-wheels) less mujoco-studio, plus playground. Why: the carry limit is
# 64 MB for everything that travels; the tracked tree is ~20 MB (results/), .whl/ ~48 MB with
# playground's 8 MB. mujoco-studio (8.7 MB) is its viewer and filament renderer: mujoco 4.0.1's
# __init__ imports its rendering modules inside try/except ImportError and its core bindings
# (mujoco/_render*.so) come from mujoco-core, so training imports nothing of it. Not yet run on
# the device (2026-12-24): the first DMC call is also this set's test.
# Use:  bash experiments/wheels_dmc.sh && WHEELS=.whl_dmc JOBS="dmc:cartpole_swingup:ppo,bppo ..." \
#         bash experiments/gpu_chain.sh     (carry [".whl_dmc"])
set -euo pipefail
[ -d .whl ] || { echo "run ../shared/device/fetch-wheels first"; exit 2; }
rm -rf .whl_dmc && mkdir -p .whl_dmc
for w in .whl/*.whl; do case $(basename "$w") in mujoco_studio-*) ;; *) cp "$w" .whl_dmc/ ;; esac; done
ls .whl_dmc/playground-*.whl >/dev/null 2>&1 || python3 -m pip download -q --no-deps --only-binary=:all: \
  --python-version 3.12 --implementation cp --platform manylinux2014_x86_64 -d .whl_dmc playground==0.2.0
du -sh .whl_dmc
