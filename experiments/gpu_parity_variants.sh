#!/usr/bin/env bash
# One device-tool call: which of brax.training's conventions closes the learning gap? On $ENV
# (default humanoid), brax PPO with $SEEDS seeds (one process per seed, so they train side by
# side) and our ppo in each variant of $VARIANTS (one process each, $SEEDS seeds vmapped), all
# at the same env steps ($STEPS per seed) and on the same evaluation protocol. Every process
# gets an equal share of the GPU's memory; only returns are compared, never speed. Each
# variant is NAME:override,override,... (NAME alone: the env's YAML); the variants are
# separated by spaces. Results: $OUT/variants_<env>.tgz (every JSON and log), and the merged
# table per variant (brax's seeds + that variant) printed last. OVERRIDES (space-separated
# key=value) apply to every process.
# Example: ENV=humanoid STEPS=6000000 SEEDS=3 VARIANTS="base recompute:unroll_length=10,recompute_adv=true" \
#   bash experiments/gpu_parity_variants.sh
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
env=${ENV:-humanoid}; seeds=${SEEDS:-3}
variants=(${VARIANTS:-base}); [ "${variants[*]}" = "-" ] && variants=()  # "-": brax's seeds only
brax_seeds=(${BRAX_SEEDS:-$(seq -s ' ' 0 $((seeds - 1)))})  # e.g. BRAX_SEEDS="1 2": the others ran earlier
[ "${brax_seeds[*]}" = "-" ] && brax_seeds=()  # "-": our variants only
dir=/tmp/variants_$env; mkdir -p $dir
procs=$(( ${#variants[@]} + ${#brax_seeds[@]} ))
export XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM:-$(python3 -c "print(round(0.9 / $procs, 3))")}
shared=(${OVERRIDES:-})  # overrides for every process (brax follows ours through the matched kwargs)
common="--env $env --steps ${STEPS:-6000000} --evals ${EVALS:-10} --eval-episodes ${EPISODES:-128} ${shared[@]/#/--override=}"
for k in "${brax_seeds[@]}"; do
  ( timeout ${TIMEOUT:-540} python3 -m overlap_jax.parity $common --seeds 1 --first-seed $k --skip-ours \
      --out $dir/brax_$k.json 2>&1 | grep -v -i warn > $dir/brax_$k.log ) &
done
for v in "${variants[@]}"; do
  name=${v%%:*}; ovr=(); [ "$name" != "$v" ] && IFS=, read -ra ovr <<< "${v#*:}"
  ( timeout ${TIMEOUT:-540} python3 -m overlap_jax.parity $common --seeds $seeds --skip-brax \
      ${ovr[@]/#/--override=} --out $dir/ours_$name.json 2>&1 | grep -v -i warn > $dir/ours_$name.log ) &
done
wait
for v in "${variants[@]}"; do
  name=${v%%:*}; echo "== $name ($v)"
  ls $dir/brax_*.json >/dev/null 2>&1 || continue  # no brax seeds in this call
  python3 -m overlap_jax.parity --merge $dir/ours_$name.json $dir/brax_*.json --out $dir/merged_$name.json \
    2>&1 | grep -v -i warn | tail -3
done
tar czf $OUT/variants_$env.tgz -C /tmp variants_$env
true
