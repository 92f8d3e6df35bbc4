"""``python -m overlap_jax.bench``: throughput benchmarks; the code is ``overlap_jax.tools.bench``."""

import sys

from overlap_jax.tools.bench import main

if __name__ == "__main__":
    sys.exit(main())
