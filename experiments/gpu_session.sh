#!/usr/bin/env bash
# One device-tool call: install the carried wheels, then the GPU checks of the core trainer and
# the throughput benchmark. Usage there:  bash experiments/gpu_session.sh   (writes into $OUT)
source experiments/gpu_env.sh
python3 -c "import jax, brax, mujoco_playground, gymnax; print('jax', jax.__version__, jax.devices())"
# 1. the README's GPU examples, shortened (few updates); each prints throughput and compile time
run() { echo "== $*"; python3 -m overlap_jax.train runs_root=$OUT/runs progress=false "$@" 2>&1 \
        | grep -v -i warn | tail -4; }
run env=humanoid algo=bppo seeds=9 total_steps=${HUMANOID_STEPS:-3276800}
run env=cheetah_run algo=btrpo beta=0.05 seeds=2 total_steps=1966080
run env=ant algo=ppo_js seeds=2 total_steps=1310720
run env=hopper algo=wpo seeds=2 total_steps=655360
# 2. the benchmark (issue 3)
if [ -z "${SKIP_BENCH:-}" ]; then
  python3 -m overlap_jax.bench --out $OUT/bench.json ${BENCH_ARGS:-} 2>&1 | grep -v -i warn | tee $OUT/bench.log | tail -30
fi
(cd $OUT && tar czf runs.tgz runs && rm -rf runs)
