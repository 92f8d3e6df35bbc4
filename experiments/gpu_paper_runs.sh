#!/usr/bin/env bash
# One device-tool call of the paper-tables plan: train each ENV:ALGO of $JOBS as its own process
# (SEEDS seeds vmapped, STEPS env steps per seed, the env's YAML layout and the algo's YAML
# hyperparameters, as `python -m overlap_jax.train env=ENV algo=ALGO` does; ENV:A,B,C trains the
# algos A, B, C as rows of one program, `sweep.algo=[A,B,C]`), all processes side by side on the
# one GPU with an equal share of its memory. Each run directory comes back without
# its checkpoints in $OUT/paper_runs.tgz (paper/<env>/<algo>/...); the last lines print every
# job's per-seed final deterministic evaluation returns.
# Example: JOBS="humanoid:ppo humanoid:bppo" STEPS=10000000 SEEDS=9 bash experiments/gpu_paper_runs.sh
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
jobs=(${JOBS:?JOBS="env:algo ..."}); n=${#jobs[@]}
export XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM:-$(python3 -c "print(round(0.9 / $n, 3))")}
root=/tmp/paper; mkdir -p $root
# GPU memory in use every 5 s (the programs' own figures are in each summary.json)
nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu --format=csv -l 5 > $root/gpu_memory.csv 2>&1 &
smi=$!; pids=()
for j in "${jobs[@]}"; do
  env=${j%%:*}; algo=${j#*:}; mkdir -p $root/$env
  sel="algo=$algo"; [[ $algo == *,* ]] && sel="sweep.algo=[$algo]" && algo=${algo//,/+}
  # checkpoint_every larger than any run: one checkpoint, at the end (it stays on the machine)
  ( timeout ${TIMEOUT:-540} python3 -m overlap_jax.train env=$env $sel seeds=${SEEDS:-9} \
      total_steps=${STEPS:-10000000} run_dir=$root/$env/$algo checkpoint_every=1000000 progress=true \
      ${OVERRIDES:-} > $root/$env/$algo.log 2>&1; echo "rc=$?" >> $root/$env/$algo.log ) &
  pids+=($!)
done
wait "${pids[@]}"; kill $smi 2>/dev/null
for j in "${jobs[@]}"; do
  env=${j%%:*}; algo=${j#*:}; algo=${algo//,/+}; echo "== $env $algo"
  grep -v -i warn $root/$env/$algo.log | grep -v "^  update" | tail -12
done
tar czf $OUT/paper_runs.tgz --exclude=checkpoints -C /tmp paper
ls -la $OUT
