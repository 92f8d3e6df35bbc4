"""TensorBoard logging (``logger=tensorboard``): the same scalars as ``metrics.csv``/``eval.csv``.

One TensorBoard run per seed (per row of a sweep) under ``RUN_DIR/tb/<name>/``, written with
tensorboardX; the step is the env-step count of that row. Tags: ``train/<metric>`` for every
name of ``trainer.METRIC_NAMES`` and ``eval/return_det`` etc. (``trainer.EVAL_NAMES``) at the
updates that were evaluated. The CSV files
are written either way; this is an extra view of them::

    tensorboard --logdir RUN_DIR/tb

``read_scalars`` reads an event directory back (tests, notebooks) without TensorBoard itself.
"""

from __future__ import annotations

import glob
import os
import struct
from typing import Mapping, Sequence

import numpy as np



def row_names(seeds: Sequence[int], rows: Sequence[Mapping] | None = None) -> list[str]:
    """``seed_<k>`` per seed; with sweep rows (``{"row", "seed", "hyper"}``) ``row_<i>_seed_<k>``."""
    if rows is None:
        return [f"seed_{s}" for s in seeds]
    return [f"row_{r['row']}_seed_{r['seed']}" for r in rows]


class TensorBoardLogger:
    """One ``SummaryWriter`` per row; ``append`` mirrors ``runs.MetricsWriter.append``."""

    def __init__(self, run_dir: str, names: Sequence[str], metric_names: Sequence[str],
                 eval_names: Sequence[str] = ()):
        # tensorboardX: ~0.4 s, only for logger=tensorboard (the default is csv), while the host
        # loop imports this module on every run
        from tensorboardX import SummaryWriter

        self.root = os.path.join(run_dir, "tb")
        self.metric_names, self.eval_names = list(metric_names), list(eval_names)
        self.writers = [SummaryWriter(logdir=os.path.join(self.root, n), flush_secs=30)
                        for n in names]

    def append(self, first_update: int, batch_size: int, metrics: Mapping[str, np.ndarray],
               eval_rows: Sequence[int] = (), offset: int = 0) -> None:
        """``metrics[name]`` has shape [rows, K] for updates first_update+1 .. first_update+K,
        for the writers ``offset, offset + 1, ...`` (a chunk of a sweep's rows); the evaluation
        names are written for the updates ``eval_rows`` (0-based in the chunk)."""
        train = {n: np.asarray(metrics[n]) for n in self.metric_names}
        evals = {n: np.asarray(metrics[n]) for n in self.eval_names if n in metrics}
        k = next(iter(train.values())).shape[1]
        rows = next(iter(train.values())).shape[0]
        for i, w in enumerate(self.writers[offset:offset + rows]):
            for j in range(k):
                step = (first_update + j + 1) * batch_size
                for name, a in train.items():
                    w.add_scalar(f"train/{name}", float(a[i, j]), global_step=step)
            for j in eval_rows:
                step = (first_update + int(j) + 1) * batch_size
                for name, a in evals.items():
                    w.add_scalar(f"eval/{name.removeprefix('eval_')}", float(a[i, j]),
                                 global_step=step)

    def flush(self) -> None:
        for w in self.writers:
            w.flush()

    def close(self) -> None:
        for w in self.writers:
            w.close()


def open_logger(logger: str | Sequence[str], run_dir: str | None, names: Sequence[str],
                metric_names: Sequence[str], eval_names: Sequence[str] = ()) -> TensorBoardLogger | None:
    """The TensorBoard logger when ``logger`` (a name, or ``Config.logger``'s tuple of names)
    holds "tensorboard" and there is a run directory."""
    if "tensorboard" not in ((logger,) if isinstance(logger, str) else tuple(logger)) or not run_dir:
        return None
    return TensorBoardLogger(run_dir, names, metric_names, eval_names)


def _records(path: str):
    """The payloads of a TFRecord file (length, crc, data, crc; crcs not checked)."""
    with open(path, "rb") as f:
        data = f.read()
    pos = 0
    while pos + 12 <= len(data):
        (n,) = struct.unpack("<Q", data[pos:pos + 8])
        yield data[pos + 12:pos + 12 + n]
        pos += 12 + n + 4


def read_scalars(logdir: str) -> dict[str, list[tuple[int, float]]]:
    """Every scalar in the event files of ``logdir``: ``{tag: [(step, value), ...]}`` in the
    order written."""
    from tensorboardX.proto import event_pb2  # deferred like SummaryWriter above: logger=tensorboard only

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(glob.glob(os.path.join(logdir, "events.out.tfevents.*"))):
        for rec in _records(path):
            ev = event_pb2.Event.FromString(rec)
            for v in ev.summary.value:
                out.setdefault(v.tag, []).append((int(ev.step), float(v.simple_value)))
    return out
