#!/usr/bin/env bash
# LunarLander's two box2d claims re-tested at 1M env steps per seed (issue 36): "BPPO without
# entropy has the best IQM" and "BPPO (entropy 0) beats PPO (entropy 0)", with ppo, bppo, btrpo,
# trpo_kl at entropy 0 x 8 seeds as the 32 rows of one program (the box2d suite's layout, 8 envs x
# 256 steps per row, 488 updates, and the appendix tables' betas), stepped by 16 host worker
# processes (the GPU machine's 16 cores; the networks run on the GPU).
#
# Measured on this 2-core CPU (--cpu, 2 workers, 2026-12-21): about 22k env steps/s over the 32
# rows, so the whole plan (32M env steps) takes about 25 minutes here; on the GPU machine's 16
# workers it should fit in one or two calls.
# Each call trains until TIMEOUT (default 540 s), then SIGTERM: the trainer writes a checkpoint and
# exits 143; the run directory comes back WITH its checkpoints (64x64 networks: small) as
# $OUT/lunar_1m.tgz. Merge here with `tar xzf lunar_1m.tgz` and call again with the same carry: a
# run directory with a checkpoint resumes (the host envs restart: docs/envs.md); a finished one
# is left as it is.
#
# Once, here:   bash experiments/gpu_lunar_1m.sh --wheels      (fills .whl_lunar/, git-ignored)
# Each call:    device run, command "bash experiments/gpu_lunar_1m.sh",
#               carry [".whl_lunar", "results/appendix/box2d/lunar_lander_1m"]
# On this CPU:  TIMEOUT=1800 bash experiments/gpu_lunar_1m.sh --cpu   (2 workers; about 25 min; a run begun here may continue on the GPU machine and back,
#               but its worker count stays the one it began with)
# After:        python -m overlap_jax.report results/appendix/box2d/lunar_lander_1m \
#                   --out results/appendix/box2d/lunar_lander_1m/report
set -uo pipefail
rd=results/appendix/box2d/lunar_lander_1m
if [ "${1:-}" = "--wheels" ]; then  # .whl without the MuJoCo/Playground wheels, plus Box2D and pygame
  mkdir -p .whl_lunar && cp .whl/*.whl .whl_lunar/ &&
    rm -f .whl_lunar/{mujoco,playground,pyopengl,trimesh,glfw}*.whl
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux2014_x86_64 -d .whl_lunar box2d==2.3.10 pygame==2.6.1 && du -sh .whl_lunar
  exit $?
fi
if [ "${1:-}" = "--cpu" ]; then  # the same plan on this machine: fewer workers, the same run directory
  workers=${WORKERS:-2}; OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
else
  workers=16; WHEELS=.whl_lunar source experiments/gpu_env.sh
  export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
fi
log=${rd}_train_$(date +%s).log  # beside the run directory: train refuses a non-empty new one
finished=$(python3 -c "import json,sys; s=json.load(open('$rd/summary.json')); print(int(not s.get('interrupted')))" 2>/dev/null)
if [ "$finished" = 1 ]; then
  echo "finished already"; rc=0
elif ls $rd/checkpoints >/dev/null 2>&1; then
  timeout ${TIMEOUT:-540} python3 -m overlap_jax.train resume=$rd > $log 2>&1; rc=$?
else
  timeout ${TIMEOUT:-540} python3 -m overlap_jax.train env=lunar_lander seeds=8 total_steps=1000000 \
    num_envs=8 num_steps=256 'sweep.algo=[ppo,bppo,btrpo,trpo_kl]' ent_coef=0 \
    algo_hyper.bppo.beta=0 algo_hyper.btrpo.beta=2 algo_hyper.trpo_kl.beta=0.1 \
    eval_episodes=5 eval_every=25 env.workers=$workers progress=true run_dir=$rd overwrite=true \
    > $log 2>&1; rc=$?
fi
grep -v -i warn $log 2>/dev/null | tail -8
echo "rc=$rc"
tar czf $OUT/lunar_1m.tgz $rd ${rd}_train_*.log
ls -la $OUT
