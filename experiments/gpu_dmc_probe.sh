#!/usr/bin/env bash
# One device call that measures DM Control's throughput before its paper programs are planned
# (none ran yet; the paper's --call-limit needs a measured env steps/s), and tests .whl_dmc/
# (experiments/wheels_dmc.sh) on the device. Per env of ENVS: the paper's 18-row half
# (sweep.algo=[ppo,bppo], 9 seeds) for UPDATES updates of Playground's layout (2048 x 480 =
# 983,040 env steps per row and update), under a timeout of PER_ENV_S; its summary.json (env steps/s,
# compile time, device, versions) and log come back as $OUT/probe_<env>.{json,log}.
# Not a result: a probe's returns after one update say nothing. Run from the repo root:
#   WHEELS=.whl_dmc ENVS="cartpole_swingup humanoid_walk" bash experiments/gpu_dmc_probe.sh
#   (carry [".whl_dmc"])
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
updates=${UPDATES:-1}; per=${PER_ENV_S:-140}
for env in ${ENVS:-cartpole_swingup humanoid_walk}; do
  rd=/tmp/probe/$env; log=$OUT/probe_$env.log
  timeout $per python3 -m overlap_jax.train env=$env seeds=9 sweep.algo=[ppo,bppo] \
    total_steps=$(( updates * 983040 )) run_dir=$rd > $log 2>&1
  echo "== $env rc=$?"; grep -v -i "warn\|OmegaConf\|resolver\|version_base" $log | tail -6
  [ -f $rd/summary.json ] && cp $rd/summary.json $OUT/probe_$env.json
done
ls -la $OUT
