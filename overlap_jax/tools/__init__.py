"""Tools on top of the run layer: report, paper, bench, parity, evaluate. They may import
``run``, ``core`` and ``envs`` (docs/layout.md)."""
