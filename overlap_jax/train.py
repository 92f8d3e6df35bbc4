"""``python -m overlap_jax.train``: the training command line; the code is ``overlap_jax.run.train``."""

import sys

from overlap_jax.run.train import main

if __name__ == "__main__":
    sys.exit(main())
