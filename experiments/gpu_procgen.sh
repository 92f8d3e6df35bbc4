#!/usr/bin/env bash
# One device-tool call of the Procgen table's plan (issue 38): GAME=<coinrun|heist|jumper|ninja>
# trains that game's one program (ppo, trpo_kl, btrpo, bppo x 3 seeds = 12 rows x 25M env steps)
# through `python -m overlap_jax.paper procgen --envs GAME --train-only`, for at most TRAIN_S
# seconds (default 480), then stops it with SIGTERM: the run finishes its chunk, checkpoints and
# exits 0, and results/paper/procgen/GAME comes back WITH its checkpoints (two IMPALA CNNs per
# row: ~5 MB for 12 rows) as $OUT/procgen_<game>.tgz. The next call with the same GAME, carrying
# results/paper/procgen back, continues it (a resumed run resets the Procgen envs: docs/envs.md).
# The machine's 16 cores step the 12 rows' ProcgenGym3Envs (64 envs each, on their own threads);
# the GPU runs the CNNs.
#
# Carry: the checkout, results/paper/procgen (after the first call) and a .whl/ of the wheels the
# GPU image lacks for this suite: the procgen recipe's (python -m overlap_jax.install procgen
# --dry-run lists them; procgen-mirror's cp312 wheel is ~47 MB) plus distrax, tfp-nightly,
# dm-tree, decorator, gast, hydra-core, omegaconf, antlr4-python3-runtime (wheels.txt's); NOT the
# MuJoCo / Brax / Playground wheels: the carry limit is 64 MiB.
#   ../shared/device/fetch-wheels procgen-mirror==0.10.7 gym3==0.3.3 gym==0.26.2 gym_notices \
#       cffi pycparser imageio filelock cloudpickle     (then drop the MuJoCo/Brax wheels from .whl)
# Assembled here on 2026-12-21 (cp312): those 10 wheels (48 MB) + antlr4, decorator, distrax,
# dm_tree, gast, gymnax, gymnasium, farama_notifications, hydra_core, omegaconf, tfp_nightly,
# tensorboardx, rliable, arch, jaxopt = 58 MB; no GPU machine could be started that day, so this
# script has not run yet. (Main's gpu_env.sh takes WHEELS=<dir>: keep this set in its own dir.)
# Merge here:  tar xzf procgen_<game>.tgz   (in the repo root)
#              python -m overlap_jax.paper procgen --summarize     (once every game has finished)
#
# Measured 2026-12-21 (H100, jax 0.11.2; GAME=coinrun TRAIN_S=240, WHEELS=.whl_procgen, carry
# [".whl_procgen", ".syslibs"]): the envs load and the first 3-row chunk compiled (28.0 GiB), but its
# first 25 updates (3 x 25 x 16,384 = 1.2M env steps) did not finish in ~250 s with the GPU at 100%:
# under 5k env steps/s for the 3 rows, against ~15 s of the CNNs' FLOPs at H100 rates. So the
# table below is not affordable as it stands (25M steps x 12 rows would be >17 h). Suspect: under
# the vmap over rows each conv has per-row kernels and lowers to a grouped convolution; on this
# CPU the same CNN's gradient costs 4.6x more at 2 rows than at 1 (experiments/conv_bench.py). Next
# call, before any training: bash -c 'source experiments/gpu_env.sh && python3 experiments/conv_bench.py'
# (carry [".whl"]; a minute or two): if `patches` beats `lax` there, Conv's GPU default changes.
# Measured 2026-12-24 (H200, conv_bench.py, BENCHMARKS.md): it is the grouped convolutions' backward
# pass: 3 vmapped rows' gradient 700 ms against 50 ms mapped (lax.map) and 17 ms for one row;
# update_rows=auto now maps SGD's gradients for CNNs on a GPU. Next call: this script as it is.
# Carry limit: the wheels (57 MB without arch) plus the checkout (the committed tree ~17 MB) is
# over 64 MiB; that call ran from a checkout with results/ moved aside (nothing here reads it).
#
# The plan (throughput as above: the call count below is an estimate that did not hold): 300M env
# steps per game. At ~50k env steps/s for the 12 rows together (16 cores stepping Procgen at
# 4-8k steps/s per core pair, measured on 2 CPU cores: BENCHMARKS.md; the CNN on the GPU not
# measured) a game needs ~100 min, i.e. ~12 calls of 8 minutes, ~50 calls for the table: far
# more than one session's 30 device minutes. Measure first: GAME=coinrun TRAIN_S=240 gives the
# steps/s in the log's last update lines. Memory: the planner estimates ~14 GiB per row (13.3 of
# it the two IMPALA CNNs' activations over a 2,048-frame minibatch; the frames themselves 0.19
# GiB), so the 12 rows run as ~3 sequential row chunks on an 80 GB H100 and ~2 on an H200, each
# chunk its own pass over the budget (the log's "memory:" lines say which); the compiled
# program's own figure is checked after compiling but only ever splits further.
source experiments/gpu_env.sh
# the GPU image has no libGL / X11 client libraries, which procgen's libenv.so links (its bundled Qt
# needs them to load, not to draw): carry copies in .syslibs/, made by experiments/syslibs.sh
[ -d .syslibs ] && export LD_LIBRARY_PATH=$PWD/.syslibs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
game=${GAME:?GAME=coinrun|heist|jumper|ninja}
out=results/paper/procgen; mkdir -p $out; log=$out/train_$game.log
python3 -c "from overlap_jax.envs import procgen; procgen.require()" || exit 1
nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu --format=csv -l 5 > $out/gpu_memory_$game.csv 2>&1 &
smi=$!
# SIGTERM after TRAIN_S: the current chunk ends, a checkpoint is written (resume=...); -k: a hard
# stop 90 s later if a chunk outlasts that, so the tarball still goes out within the call
timeout -k 90 ${TRAIN_S:-480} python3 -m overlap_jax.paper procgen --envs $game --out $out --train-only \
  progress=true > $log 2>&1
rc=$?
kill $smi 2>/dev/null
grep -v -i warn $log | grep -v "^  update" | tail -30
grep "^  update" $log | tail -3
echo "rc=$rc"
tar czf $OUT/procgen_$game.tgz $out/$game $out/*_$game.*
ls -la $OUT
