#!/usr/bin/env bash
# Beyond the paper's baselines (issue 23), on CPU: ppo, bppo, btrpo, trpo_kl (minibatch SGD, one
# program), btrpo_adaptive, ppo_kl_adaptive (adaptive_beta is static: their own program) and trpo,
# btrpo_natural (the natural step: their own program), SEEDS seeds each, every other setting the
# env's YAML; then one report over the three programs. Resumable: a finished program is skipped.
#   bash experiments/beyond.sh cartpole            # 200k steps per seed (the YAML's budget)
#   STEPS=500000 bash experiments/beyond.sh mountain_car_continuous
# Results: results/beyond/<env>/{sgd,adaptive,natural}/ (metrics.csv stays out of git) and
# results/beyond/<env>/report/.
set -eu
env=${1:?env}; seeds=${SEEDS:-4}; out=results/beyond/$env
steps=${STEPS:+total_steps=$STEPS}
train() {  # name, algos
  if [ -f "$out/$1/summary.json" ]; then echo "$out/$1: done before"; return; fi
  if [ -d "$out/$1" ]; then python -m overlap_jax.train resume="$out/$1" progress=false; return; fi
  python -m overlap_jax.train env="$env" "sweep.algo=[$2]" seeds="$seeds" $steps run_dir="$out/$1" progress=false
}
train sgd ppo,bppo,btrpo,trpo_kl
train adaptive btrpo_adaptive,ppo_kl_adaptive
train natural trpo,btrpo_natural
python -m overlap_jax.report "$out/sgd" "$out/adaptive" "$out/natural" --out "$out/report"
