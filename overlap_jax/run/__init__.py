"""The run layer: host-side running (configuration, rows, memory, the program builder, devices,
the host loop, checkpoints, loggers, sweeps, resume, the training command line, install).
It imports ``core``, ``envs`` and itself, never ``tools`` (docs/layout.md)."""
