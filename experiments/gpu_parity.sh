#!/usr/bin/env bash
# One device-tool call for issue 3's learning parity: brax PPO vs our ppo, $SEEDS seeds each, at
# equal env steps ($STEPS per seed, or STEPS_<env>), deterministic evaluations, for each env of
# $ENVS. The envs run as concurrent processes, each with its share of the GPU's memory (their
# compiles overlap the others' training; only returns are compared here, never speed), and a
# persistent compilation cache lets brax's second and later seeds reuse its first seed's compile.
# With ABLATION_ENV set, `experiments/ablation.py --env $ABLATION_ENV` runs beside them (issue 6),
# one process per table (their programs compile in parallel on the host's cores); the run
# directories (without checkpoints) and per-table results come back as
# $OUT/ablation_$ABLATION_ENV.tgz, and
# `ablation.py --runs-root <unpacked>/runs` reads them back into one results directory.
# Example: ENVS=humanoid,ant STEPS_humanoid=5000000 STEPS=8000000 SEEDS=3 PARITY_MEM=0.3 \
#   ABLATION_ENV=cartpole ABLATION_MEM=0.12 bash experiments/gpu_parity.sh
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
envs=(${ENVS//,/ })
tables=(${ABLATION_TABLES:-clip beta})
[ -n "${ABLATION_ENV:-}" ] || tables=()
# memory shares: the parity runs get PARITY_MEM each (default 0.9 split evenly), every ablation
# table ABLATION_MEM
for env in "${envs[@]}"; do
  steps_var=STEPS_$env
  ( export XLA_PYTHON_CLIENT_MEM_FRACTION=${PARITY_MEM:-$(python3 -c "print(round(0.9 / ${#envs[@]}, 2))")}
    timeout ${PARITY_TIMEOUT:-540} python3 -m overlap_jax.parity --env $env --steps ${!steps_var:-${STEPS:-20000000}} \
      --seeds ${SEEDS:-3} --evals ${EVALS:-10} --out $OUT/parity_$env.json ${PARITY_ARGS:-} 2>&1 \
      | grep -v -i warn > $OUT/parity_$env.log ) &
done
for t in "${tables[@]}"; do
  ( export XLA_PYTHON_CLIENT_MEM_FRACTION=${ABLATION_MEM:-0.1}
    timeout ${ABLATION_TIMEOUT:-540} python3 experiments/ablation.py --env $ABLATION_ENV --tables $t \
      --runs-root /tmp/ablation/runs --out /tmp/ablation/results_$t ${ABLATION_ARGS:-} 2>&1 \
      | grep -v -i warn > /tmp/ablation_$t.log ) &
done
wait
for env in "${envs[@]}"; do echo "== $env"; tail -16 $OUT/parity_$env.log; done
if [ ${#tables[@]} -gt 0 ]; then
  cp /tmp/ablation_*.log /tmp/ablation/
  # checkpoints stay behind: with them the tarball passes the 16 MB a returned file may have
  tar czf $OUT/ablation_$ABLATION_ENV.tgz --exclude='checkpoint*' -C /tmp/ablation .
  for t in "${tables[@]}"; do echo "== ablation $ABLATION_ENV $t"; tail -4 /tmp/ablation_$t.log; done
fi
true
