"""overlap_jax: on-policy policy optimisation with overlap-geometry trust regions in JAX.

Sub-packages (docs/layout.md; imports go one way, tools -> run -> core -> envs): ``core`` (what
runs inside the compiled program: ``surrogates``, ``divergences``, ``networks``, ``rollout``,
``gae``, ``trainer`` with ``make_train``, ``rules``), ``envs`` (the env sources), ``run`` (host
side: ``config`` with ``load``, ``runs``, the program builder, the host loop) and ``tools``
(report, paper, bench, parity, evaluate). The commands are ``python -m overlap_jax.train`` and
its siblings, thin modules at the top level.
"""

import os as _os

# XLA:CPU (jax 0.10.2, 2 cores) was seen to wedge forever in block_until_ready on our vmapped
# while-loop programs when another process loaded the CPUs: every thread asleep, waiting for work.
# Single-threaded Eigen (as reported upstream for the same symptom) made it rarer here but did not
# remove it entirely under heavy contention; alone on the machine no hang was seen. The flag only
# affects the CPU backend, only if set before JAX initialises its backends, and costs nothing
# measurable for these small networks. OVERLAP_JAX_EIGEN_THREADS=1 keeps XLA's default.
# Here, at import, and not in the entry points: a notebook or script that imports the package
# and then trains in-process runs the same programs as the CLI and needs it as much; it is set
# only where the caller has not chosen the flag (nor an XLA_FLAGS with it) already.
if _os.environ.get("OVERLAP_JAX_EIGEN_THREADS") != "1" and \
        "xla_cpu_multi_thread_eigen" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

__version__ = "0.1.0"
