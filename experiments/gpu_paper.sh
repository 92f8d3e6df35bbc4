#!/usr/bin/env bash
# One device-tool call of the paper-tables plan (issue 21). CALL=n picks the n-th call of the plan
# below; or give SUITE, ENVS (comma-separated) and ARGS (more `overlap_jax.paper` arguments, e.g.
# "--algos ppo,bppo") yourself. The call trains through `python -m overlap_jax.paper SUITE --envs
# ENVS --out results/paper/SUITE` in the device's copy of the checkout, so the envs whose runs are
# already committed there are read back, not retrained; then results/paper/SUITE comes back
# WITHOUT checkpoints as $OUT/paper_<suite>.tgz, with the training log and a GPU memory log.
# Merge here:  tar xzf paper_<suite>.tgz   (in the repo root; it holds results/paper/<suite>/...)
#              (metrics.csv stays local, not committed: docs/paper.md)
#              python -m overlap_jax.paper <suite> --summarize
#
# The plan (issue 44), each call well inside 10 minutes. A 36-row env at 10M steps needs ~580 s on
# an H100 (ant: 667k env steps/s, 2026-12-24), so every 36-row env is two 18-row programs
# (--algos ppo,bppo / --algos trpo_kl,btrpo), two of them per call through experiments/gpu_chain.sh
# (one deadline, results re-packed after each program). Done: humanoid (CALL 1, 2), ant and
# inverted_pendulum, hopper (both halves, one H200 call: 907k and 896k env steps/s), walker2d
# (one half per call, H200: 436k and 467k env steps/s, ~475-489 s with compile), halfcheetah's
# ppo, trpo_kl and btrpo (one algo per call, H100: 221k env steps/s, 463-494 s a call) (2026-12-24).
# What is left is experiments/gpu_plan.py: the calls as data, their status from results/paper and
# their estimates from the measured throughputs; `python experiments/gpu_plan.py --next` prints
# the next call's command and carry. Measured 2026-12-24 for it: halfcheetah's 18-row half at
# 300k env steps/s (H200), ~600 s of training plus a 75 s compile, which no call holds (it stopped
# at update 24 of 30; its checkpoint was lost with the machine), so one algo per call; DM Control
# (experiments/gpu_dmc_probe.sh, H100, 18 rows, 1-2 updates; .whl_dmc installs and trains there):
# cartpole_swingup 2.06M env steps/s within a 6-row span (686k overall with evaluation, 1 update),
# humanoid_walk 168k within a 4-row span, compile 27 s and 88 s, both planned in several spans by
# an estimate 3.4-3.7x the compiled program's figure, which memory.replan now regrows.
# Throughputs not yet measured for dmc: `paper --call-limit`
# (passed TIMEOUT below) refuses only what a measured throughput says cannot fit; an unmeasured
# program that runs past TIMEOUT gives nothing back but its log. Run the chain from a snapshot of a
# commit when other work is uncommitted (git archive HEAD overlap_jax experiments pyproject.toml
# into .snap/, `cd .snap`, WHEELS=../.whl) and pass OVERLAP_JAX_COMMIT=<sha> for summary.json.
# The older per-call list (CALL=n) stays for the calls that ran:
#   1  mujoco humanoid, ppo + bppo              18 rows x 10M steps
#   2  mujoco humanoid, trpo_kl + btrpo         18 rows x 10M
#   3-8 (two 36-row envs per call) cannot fit a call: superseded by the chains above
#   9  superseded: mujoco_v5 runs on the CPU, its -v5 tasks stepped by envpool's C++ ports
#  10 robustness (issue 37) on humanoid, the brax layout: ppo, bppo, btrpo, trpo_kl x lr {1e-4 ...
#      3e-2} x 3 seeds (72 rows, one program) and trpo x 3 seeds, 3,276,800 steps per row (10
#      updates of 2048 x 160): 246M steps, ~4.3 min at the 9-row 0.95M steps/s (more rows should
#      only fill the GPU better; not measured) plus two compiles (~35 s each):
#      `python3 experiments/robustness.py --envs humanoid --axes lr --train-only`. Its checkpoints
#      (every row's 2048 MJX env states) stay on the device; if the call runs past TIMEOUT, call
#      again on a fresh machine with a smaller budget (ROBUSTNESS_ARGS="--steps-scale 0.6").
#      results/robustness/humanoid comes back as $OUT/robustness_humanoid.tgz; merge with
#      tar xzf robustness_humanoid.tgz && python experiments/robustness.py --summarize
#      (which then adds humanoid to every lr figure). Not run yet.
source experiments/gpu_env.sh
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
case ${CALL:-} in
  1) SUITE=mujoco ENVS=humanoid ARGS="--algos ppo,bppo" ;;
  2) SUITE=mujoco ENVS=humanoid ARGS="--algos trpo_kl,btrpo" ;;
  3) SUITE=mujoco ENVS=hopper,inverted_pendulum ;;
  4) SUITE=mujoco ENVS=walker2d,halfcheetah ;;
  5) SUITE=mujoco ENVS=ant ;;
  6) SUITE=dmc ENVS=cartpole_swingup,walker_walk ;;
  7) SUITE=dmc ENVS=cheetah_run,hopper_hop ;;
  8) SUITE=dmc ENVS=humanoid_walk ;;
  10) out=results/robustness; mkdir -p $out; log=$out/train_humanoid.log
      timeout ${TIMEOUT:-560} python3 experiments/robustness.py --envs humanoid --axes lr --train-only \
        ${ROBUSTNESS_ARGS:-} progress=true > $log 2>&1
      rc=$?; grep -v -i warn $log | grep -v "^  update" | tail -40; echo "rc=$rc"
      tar czf $OUT/robustness_humanoid.tgz --exclude=checkpoints $out/humanoid $log; ls -la $OUT
      exit $rc ;;
  "") ;;
  *) echo "CALL must be 1-10"; exit 2 ;;
esac
suite=${SUITE:?SUITE=mujoco|dmc}; envs=${ENVS:?ENVS=env,env}; out=results/paper/$suite; mkdir -p $out
tag=${envs//,/_}${ARGS:+_${ARGS//[^a-z_,]/}}; log=$out/train_$tag.log
nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu --format=csv -l 5 > $out/gpu_memory_$tag.csv 2>&1 &
smi=$!
# --call-limit: refused at once (exit 2) where the measured throughput says it cannot finish
timeout ${TIMEOUT:-560} python3 -m overlap_jax.paper $suite --envs $envs --out $out --train-only \
  --call-limit ${TIMEOUT:-560} ${ARGS:-} progress=true > $log 2>&1
rc=$?
kill $smi 2>/dev/null
grep -v -i warn $log | grep -v "^  update" | tail -40
grep "^  update" $log | tail -3
echo "rc=$rc"
exclude=--exclude=checkpoints
tar czf $OUT/paper_$suite.tgz $exclude $out
ls -la $OUT
