#!/usr/bin/env bash
# One device-tool call for issue 3's learning parity: brax PPO vs our ppo, $SEEDS seeds each, at
# equal env steps ($STEPS per seed), deterministic evaluations, for each env of $ENVS.
# Example: ENVS=humanoid,ant STEPS=20000000 SEEDS=3 bash experiments/gpu_parity.sh
source experiments/gpu_env.sh
for env in ${ENVS//,/ }; do
  timeout ${PARITY_TIMEOUT:-560} python3 -m overlap_jax.parity --env $env --steps ${STEPS:-20000000} \
    --seeds ${SEEDS:-3} --evals ${EVALS:-10} --out $OUT/parity_$env.json ${PARITY_ARGS:-} 2>&1 \
    | grep -v -i warn | tee $OUT/parity_$env.log | tail -16
done
