#!/usr/bin/env bash
# One device-tool call for issue 3: the benchmark (ceiling at 1 and N seeds' batch, ours ppo/bppo
# at 1 and N seeds, brax PPO) for $ENVS, after optional per-phase profiles ($PROFILE_ENV), then
# the CLI's compile and speed for one seed ($CLI_ENV). TRACE_ENV first traces our update
# (experiments/profile_trace.py: device time per phase) for TRACE_SEEDS (default 1).
source experiments/gpu_env.sh
if [ -n "${TRACE_ENV:-}" ]; then
  for s in ${TRACE_SEEDS:-1}; do
    timeout ${TRACE_TIMEOUT:-120} python3 experiments/profile_trace.py --env $TRACE_ENV --seeds $s \
      --out $OUT/trace_${TRACE_ENV}_$s.json ${TRACE_ARGS:-} 2>&1 | grep -v -i warn | tail -16
  done
fi
if [ -n "${PROFILE_ENV:-}" ]; then
  timeout ${PROFILE_TIMEOUT:-150} python3 experiments/profile_phases.py --env $PROFILE_ENV --seeds ${PROFILE_SEEDS:-1,9} --out $OUT/phases_$PROFILE_ENV.json \
    --phases ${PHASES:-diag,update,update_noeval,quantile} 2>&1 | grep -v -i warn \
    | tee $OUT/phases_$PROFILE_ENV.log | tail -12
fi
timeout ${BENCH_TIMEOUT:-420} python3 -m overlap_jax.bench --envs ${ENVS:-humanoid} --seeds 9 --updates ${UPDATES:-2} \
  --peer-steps ${PEER_STEPS:-3000000} --out $OUT/bench.json --markdown $OUT/bench.md ${BENCH_ARGS:-} 2>&1 \
  | grep -v -i warn | tee $OUT/bench.log | grep -v "^\[bench\] device" | tail -12
if [ -n "${CLI_ENV:-}" ]; then
  # the CLI's own compile (chunk, init and evaluation programs compiled concurrently) and speed
  # for one seed over CLI_STEPS env steps (default: 3 humanoid updates); the summary comes back
  # as $OUT/cli_summary.json
  timeout ${CLI_TIMEOUT:-100} python3 -m overlap_jax.train env=$CLI_ENV algo=ppo seeds=1 \
    total_steps=${CLI_STEPS:-983040} progress=false run_dir=/tmp/cli_run 2>&1 | grep -v -i warn | tail -4
  cp /tmp/cli_run/summary.json $OUT/cli_summary.json 2>/dev/null
fi
