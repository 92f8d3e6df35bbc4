#!/usr/bin/env bash
# Several programs of the paper plan in ONE device call, under one deadline (issue 44). Each job
# is `suite:env[,env]:algos` (algos "" = the env's whole program) and runs through
# experiments/gpu_paper.sh with TIMEOUT = what is left of DEADLINE (seconds from the start, default
# 555) less TAR_S for packing; a job that would get under MIN_S is skipped and said so. Every job
# re-packs results/paper/<suite> (without checkpoints) into $OUT/paper_<suite>.tgz, so the programs
# that finished come back even when a later one is cut off by its timeout.
#   JOBS="mujoco:hopper:ppo,bppo mujoco:hopper:trpo_kl,btrpo" bash experiments/gpu_chain.sh
# Two 18-row programs of one env share their compiled shape, so the second compile is a cache hit
# (JAX_COMPILATION_CACHE_DIR, set by gpu_paper.sh) where the rows' static config agrees.
set -uo pipefail
t0=$(date +%s); deadline=${DEADLINE:-555}; tar_s=${TAR_S:-20}; min_s=${MIN_S:-150}
rc_all=0
for job in ${JOBS:?JOBS=\"suite:env:algos ...\"}; do
  IFS=: read -r suite envs algos <<< "$job"
  left=$(( deadline - ($(date +%s) - t0) - tar_s ))
  if [ $left -lt $min_s ]; then echo "== chain: $job skipped, ${left}s left (< MIN_S=$min_s)"; rc_all=3; continue; fi
  echo "== chain: $job, TIMEOUT=${left}s, at +$(( $(date +%s) - t0 ))s"
  SUITE=$suite ENVS=$envs ARGS="${algos:+--algos $algos}" TIMEOUT=$left bash experiments/gpu_paper.sh
  rc=$?; echo "== chain: $job rc=$rc at +$(( $(date +%s) - t0 ))s"; [ $rc -ne 0 ] && rc_all=$rc
done
exit $rc_all
