"""``python -m overlap_jax.report``: IQM tables, aggregates and figures; the code is ``overlap_jax.tools.report``."""

import sys

from overlap_jax.tools.report import main

if __name__ == "__main__":
    sys.exit(main())
