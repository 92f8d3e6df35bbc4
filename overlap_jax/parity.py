"""``python -m overlap_jax.parity``: learning parity with brax.training PPO; the code is ``overlap_jax.tools.parity``."""

import sys

from overlap_jax.tools.parity import main

if __name__ == "__main__":
    sys.exit(main())
