#!/usr/bin/env bash
# One device-tool call for issue 3's learning parity: brax PPO vs our ppo, $SEEDS seeds each, at
# equal env steps ($STEPS per seed, or STEPS_<env>), deterministic evaluations, for each env of
# $ENVS. The envs run as concurrent processes, each with its share of the GPU's memory (their
# compiles overlap the others' training; only returns are compared here, never speed), and a
# persistent compilation cache lets brax's second and later seeds reuse its first seed's compile.
# With ABLATION_ENV set, `experiments/ablation.py --env $ABLATION_ENV` runs beside them (issue 6);
# its results and run directories come back as $OUT/ablation_$ABLATION_ENV.tgz.
# Example: ENVS=humanoid,ant STEPS_humanoid=5000000 STEPS=10000000 SEEDS=3 ABLATION_ENV=cartpole \
#   bash experiments/gpu_parity.sh
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
envs=(${ENVS//,/ })
jobs=$(( ${#envs[@]} + (${ABLATION_ENV:+1}+0) ))
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $jobs, 2))")
for env in "${envs[@]}"; do
  steps_var=STEPS_$env
  ( timeout ${PARITY_TIMEOUT:-540} python3 -m overlap_jax.parity --env $env --steps ${!steps_var:-${STEPS:-20000000}} \
      --seeds ${SEEDS:-3} --evals ${EVALS:-10} --out $OUT/parity_$env.json ${PARITY_ARGS:-} 2>&1 \
      | grep -v -i warn > $OUT/parity_$env.log ) &
done
if [ -n "${ABLATION_ENV:-}" ]; then
  ( timeout ${ABLATION_TIMEOUT:-540} python3 experiments/ablation.py --env $ABLATION_ENV \
      --runs-root /tmp/ablation/runs --out /tmp/ablation/results ${ABLATION_ARGS:-} 2>&1 \
      | grep -v -i warn > $OUT/ablation_$ABLATION_ENV.log
    tar czf $OUT/ablation_$ABLATION_ENV.tgz -C /tmp/ablation . ) &
fi
wait
for env in "${envs[@]}"; do echo "== $env"; tail -16 $OUT/parity_$env.log; done
[ -n "${ABLATION_ENV:-}" ] && { echo "== ablation $ABLATION_ENV"; tail -8 $OUT/ablation_$ABLATION_ENV.log; }
true
