#!/usr/bin/env bash
# One device-tool call (issue 21): algorithms as rows of one program against one program per
# algorithm, on $ENV (default humanoid): (A) `sweep.algo=[ppo,trpo_kl,btrpo,bppo] seeds=9`, 36 rows
# in one program; (B) `algo=<id> seeds=9` for each of the four, one after another (what a user
# ran before). Each trains $UPDATES updates (default 4, one per chunk) with no evaluation and
# no checkpoint; every process's compile time and env steps/s come from its summary.json, its
# compiled program's memory from its log, and the GPU's memory in use (XLA's allocator growing
# on demand, no preallocation) is sampled every second. Prints one table; results in
# $OUT/algo_rows_<env>.json.
# Example: ENV=ant bash experiments/gpu_algo_rows_bench.sh
source experiments/gpu_env.sh
export XLA_PYTHON_CLIENT_PREALLOCATE=false
env=${ENV:-humanoid}; dir=/tmp/algo_rows_$env; mkdir -p $dir
batch=$(python3 -c "from overlap_jax.run import config; print(config.load(['env=$env']).static.batch_size)")
steps=$(( batch * ${UPDATES:-4} ))
common="env=$env seeds=9 total_steps=$steps updates_per_chunk=1 eval_every=0 progress=false checkpoint_every=1000000"
one() {  # name, overrides...
  local name=$1; shift
  nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 1000 > $dir/mem_$name.txt 2>/dev/null &
  local smi=$!; local t0=$(date +%s.%N)
  python3 -m overlap_jax.train $common "$@" run_dir=$dir/$name > $dir/$name.log 2>&1
  echo "rc=$? wall=$(python3 -c "import time; print(round(time.time() - $t0, 1))")" >> $dir/$name.log
  kill $smi 2>/dev/null; rm -rf $dir/$name/checkpoints
}
one rows36 'sweep.algo=[ppo,trpo_kl,btrpo,bppo]'
for a in ppo trpo_kl btrpo bppo; do one sep_$a algo=$a; done
python3 - "$dir" "$env" > $OUT/algo_rows_$env.json <<'PY'
import json, re, sys, os
d, env = sys.argv[1], sys.argv[2]
out = {"env": env, "programs": {}}
for name in ["rows36", "sep_ppo", "sep_trpo_kl", "sep_btrpo", "sep_bppo"]:
    s = json.load(open(os.path.join(d, name, "summary.json")))
    log = open(os.path.join(d, name + ".log")).read()
    mem = [int(x) for x in open(os.path.join(d, f"mem_{name}.txt")).read().split() if x.isdigit()]
    comp = re.findall(r"compiled program uses ([\d.]+) MiB", log)
    out["programs"][name] = {"rows": len(s["rows"]), "compile_s": s["compile_time_s"],
        "train_s": s["train_time_s"], "env_steps_per_sec": s["env_steps_per_sec"],
        "compiled_mib": float(comp[-1]) if comp else None, "gpu_peak_mib": max(mem) if mem else None,
        "wall_s": float(re.findall(r"wall=([\d.]+)", log)[-1]), "device": s["device"]}
sep = [out["programs"][f"sep_{a}"] for a in ("ppo", "trpo_kl", "btrpo", "bppo")]
one = out["programs"]["rows36"]
out["four_programs"] = {"compile_s": sum(p["compile_s"] for p in sep), "wall_s": sum(p["wall_s"] for p in sep),
    "env_steps_per_sec": sum(p["env_steps_per_sec"] * p["train_s"] for p in sep) / sum(p["train_s"] for p in sep),
    "gpu_peak_mib": max(p["gpu_peak_mib"] or 0 for p in sep)}
out["ratio_steps_per_sec"] = one["env_steps_per_sec"] / out["four_programs"]["env_steps_per_sec"]
print(json.dumps(out, indent=1))
PY
cat $OUT/algo_rows_$env.json
