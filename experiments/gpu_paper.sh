#!/usr/bin/env bash
# One device-tool call of the paper-tables plan (issue 21): train the envs $ENVS (comma-separated)
# of suite $SUITE through `python -m overlap_jax.paper` (each env one program: algos x seeds as
# rows), then bring the run directories back WITHOUT checkpoints as $OUT/paper_<suite>.tgz
# (paper/<suite>/<env>/run/...), with the GPU memory log. Merge here with
#   tar xzf paper_<suite>.tgz -C /tmp && cp -r /tmp/paper/<suite>/<env> results/paper/<suite>/ \
#   && python -m overlap_jax.paper <suite> --summarize --not-run-reason "..."
# Extra arguments for the paper command (e.g. --budget-scale 0.5) go in $ARGS.
# Example: SUITE=mujoco ENVS=humanoid bash experiments/gpu_paper.sh
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
suite=${SUITE:?SUITE=mujoco|dmc}; envs=${ENVS:?ENVS=env,env}; root=/tmp/paper; mkdir -p $root/$suite
log=$root/$suite/train_${envs//,/_}.log
nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu --format=csv -l 5 > $root/$suite/gpu_memory_${envs//,/_}.csv 2>&1 &
smi=$!
timeout ${TIMEOUT:-560} python3 -m overlap_jax.paper $suite --envs $envs --out $root/$suite --train-only \
  ${ARGS:-} progress=true > $log 2>&1
rc=$?
kill $smi 2>/dev/null
grep -v -i warn $log | grep -v "^  update" | tail -40
grep "^  update" $log | tail -3
echo "rc=$rc"
tar czf $OUT/paper_$suite.tgz --exclude=checkpoints -C /tmp paper
ls -la $OUT
