"""``python -m overlap_jax.evaluate``: a checkpoint's evaluation and rendering; the code is ``overlap_jax.tools.evaluate``."""

import sys

from overlap_jax.tools.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
