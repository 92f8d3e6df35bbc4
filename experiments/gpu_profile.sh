#!/usr/bin/env bash
# One device-tool call for issue 3: per-phase profile of the humanoid update at 1 and 9 seeds,
# then brax.training PPO on the same env and layout. Writes JSON/logs into $OUT.
source experiments/gpu_env.sh
ENV=${ENV:-humanoid}
python3 experiments/profile_phases.py --env $ENV --seeds ${SEEDS:-1,9} --out $OUT/phases_$ENV.json \
  ${PROFILE_ARGS:-} 2>&1 | grep -v -i warn | tee $OUT/phases_$ENV.log | tail -14
if [ -z "${SKIP_PEER:-}" ]; then
  python3 -m overlap_jax.bench --envs $ENV --parts peer --peer-steps ${PEER_STEPS:-3000000} \
    --out $OUT/peer_$ENV.json 2>&1 | grep -v -i warn | tee $OUT/peer_$ENV.log | tail -4
fi
