#!/usr/bin/env bash
# The device-tool calls of issue 25 (performance round 2), one per CALL, each well inside 10
# minutes; every number they print comes back under $OUT (the result files of the scripts they
# call). Run:  CALL=n bash experiments/gpu_perf.sh   (device tool, carry [".whl"])
#
#   1-3  one seed against brax.training PPO at the matched layout, 9 seeds too, with the env's
#        ceiling at both batch sizes, all in one call per env (experiments/gpu_bench.sh):
#        1 humanoid, 2 ant, 3 cheetah_run
#   4    the paper-tables workload: humanoid (2048 envs x 160 steps), 4 algos x 9 seeds as rows of one program (what
#        `python -m overlap_jax.paper mujoco` trains), 12 updates, against the env's own ceiling
#        at the same total number of envs (36 x num_envs), in the same call; the CLI's compile
#        wall time (command start to first update) is in its summary.json
#   5    ant parity with brax at equal env steps, 3 seeds each, entropy=tanh_sample on our side
#        (experiments/gpu_parity.sh; Welch's t in parity_ant.json)
#   6    issue 24: Gymnasium's MuJoCo -v5 tasks through the host-env bridge on the machine's 16
#        cores (env.workers=16) against Gymnasium's SyncVectorEnv, humanoid_v5 and ant_v5, 9 rows x
#        8 envs (experiments/host_bridge_bench.py; needs the imageio wheel in .whl:
#        ../shared/device/fetch-wheels imageio==2.38.2)
# MuJoCo Warp against MJX needs warp-lang and mujoco-warp wheels for Python 3.12 in .whl/
# (../shared/device/fetch-wheels warp-lang==V mujoco-warp==V); check the carry limit (64 MB)
# before planning that call.
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
case ${CALL:-} in
  1|2|3)
    env=$(echo humanoid ant cheetah_run | cut -d' ' -f${CALL})
    ENVS=$env UPDATES=${UPDATES:-3} CLI_ENV=$env bash experiments/gpu_bench.sh ;;
  4)
    timeout 200 python3 -m overlap_jax.bench --envs humanoid --seeds 36 --parts ceiling,ceiling_n \
      --skip-peer --out $OUT/ceiling_36.json 2>&1 | grep -v -i warn | tail -6
    start=$(date +%s.%N)
    timeout 330 python3 -m overlap_jax.train env=humanoid 'sweep.algo=[ppo,trpo_kl,btrpo,bppo]' seeds=9 \
      total_steps=$((12 * 2048 * 160)) updates_per_chunk=1 eval_every=0 progress=true \
      run_dir=/tmp/workload 2>&1 | grep -v -i warn | grep -v "^  update" | tail -8
    echo "wall from command start: $(python3 -c "import time; print(round(time.time() - $start, 1))") s"
    cp /tmp/workload/summary.json $OUT/workload_summary.json 2>/dev/null ;;
  5)
    ENVS=ant STEPS=${STEPS:-20000000} SEEDS=3 PARITY_ARGS="--override entropy=tanh_sample" \
      bash experiments/gpu_parity.sh ;;
  6)
    for env in humanoid_v5 ant_v5; do
      timeout 250 python3 experiments/host_bridge_bench.py --env $env --rows 9 --envs 8 --steps 128 \
        --repeats 2 --workers 16 --out $OUT/host_bridge_$env.json 2>&1 | grep -v -i warn | tail -6
    done ;;
  *) echo "CALL must be 1-6"; exit 2 ;;
esac
ls -la $OUT
