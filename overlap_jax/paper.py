"""``python -m overlap_jax.paper``: the paper's tables; the code is ``overlap_jax.tools.paper``."""

import sys

from overlap_jax.tools.paper import main

if __name__ == "__main__":
    sys.exit(main())
