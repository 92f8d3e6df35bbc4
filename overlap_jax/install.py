"""``python -m overlap_jax.install``: one-line installs of env sources; the code is ``overlap_jax.run.install``."""

import sys

from overlap_jax.run.install import main

if __name__ == "__main__":
    sys.exit(main())
