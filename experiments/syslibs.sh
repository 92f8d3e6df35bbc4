#!/usr/bin/env bash
# Fill .syslibs/ (git-ignored) with the system libraries procgen's libenv.so links that the GPU
# image lacks (libGL, libGLX, libGLdispatch, X11/xcb and their few dependencies, glib): this
# machine's copies of what `ldd` resolves outside the wheel and outside glibc / libstdc++ / zlib.
# About 5 MB; carry it with the Procgen wheels (experiments/gpu_procgen.sh). Needs procgen
# installed here (python -m overlap_jax.install procgen).
set -euo pipefail
lib=$(python3 -c "import os, procgen; print(os.path.join(os.path.dirname(procgen.__file__), 'data/prebuilt/libenv.so'))")
mkdir -p .syslibs
for l in $(ldd "$lib" | awk '/=> \/(usr\/)?lib/ {print $3}'); do
  case $(basename "$l") in
    libc.so*|libm.so*|libpthread*|libdl.so*|librt.so*|libresolv*|libstdc++*|libgcc_s*|libz.so*) ;;
    *) cp -L "$l" .syslibs/ ;;
  esac
done
ls .syslibs && du -sh .syslibs
