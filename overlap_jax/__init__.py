"""overlap_jax: on-policy policy optimisation with overlap-geometry trust regions in JAX.

Modules: ``surrogates`` (the SPEC section 2 family), ``divergences`` (section 3), ``networks``,
``envs``, ``rollout``, ``gae``, ``trainer`` (``make_train``), ``config`` (``load``), ``runs``,
and the CLI ``python -m overlap_jax.train``.
"""

import os as _os

# XLA:CPU's multi-threaded Eigen pool can wedge forever (all threads asleep in
# block_until_ready) on vmapped while-loop programs like ours; seen here on jax 0.10.2 with a
# 2-core machine. Single-threaded Eigen avoids it and costs nothing measurable for these small
# networks. Only affects the CPU backend, and only if set before JAX initialises its backends;
# set OVERLAP_JAX_EIGEN_THREADS=1 to keep XLA's default.
if _os.environ.get("OVERLAP_JAX_EIGEN_THREADS") != "1" and \
        "xla_cpu_multi_thread_eigen" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

__version__ = "0.1.0"
