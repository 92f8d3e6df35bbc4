"""Checkpoints of the full train state: ``RUN_DIR/checkpoints/<update>/`` (orbax).

Each checkpoint holds two orbax items:

* ``state``: the whole vmapped ``TrainState`` (leading axis = seeds/rows): parameters, optimiser
  state, observation normaliser, env state, RNG keys, update counters, adaptive beta;
* ``meta``: JSON with the format version, the update count, env/algo, every static field, the
  number of rows, the resolved config, a SHA-256 digest of every array of ``state`` and the
  host-side record needed to resume exactly (per-update training returns, NaN/Inf failures).

Writes are atomic: orbax writes ``<update>.orbax-checkpoint-tmp-*`` and renames it when complete;
only directories named by a plain number are checkpoints, so a crash mid-write leaves nothing
that loads. ``restore`` checks the metadata against the run's configuration (env, algo, network
shapes, ...) and the digest against the arrays read back; every problem is one ``ConfigError``
line naming the file and what was expected.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import re
import shutil
import threading
import time
from typing import Any

import jax
import numpy as np

from overlap_jax import __version__
from overlap_jax.run import runs
from overlap_jax.core.options import ConfigError
from overlap_jax.run.config import to_dict
from overlap_jax.run.schema import Config, static_values
from overlap_jax.run.runs import StorageError

FORMAT = 1
SUBDIR = "checkpoints"


def directory(run_dir: str) -> str:
    return os.path.join(os.path.abspath(run_dir), SUBDIR)


def updates(run_dir: str) -> list[int]:
    """Updates of the complete checkpoints in ``run_dir``, ascending (temporary directories of
    unfinished writes, and run directories, are not checkpoints)."""
    return runs.checkpoint_updates(os.path.abspath(run_dir))


def latest(run_dir: str) -> int | None:
    u = updates(run_dir)
    return u[-1] if u else None


def digest(state: Any) -> str:
    """SHA-256 over the dtype, shape and bytes of every array of ``state``, in tree order."""
    h = hashlib.sha256()
    for x in jax.tree.leaves(jax.device_get(state)):
        x = np.ascontiguousarray(x)
        h.update(f"{x.dtype.str}{x.shape}".encode())
        h.update(x.tobytes())
    return h.hexdigest()


def _empty(x: Any) -> bool:
    return math.prod(np.shape(x)) == 0


def _storable(tree: Any) -> Any:
    """Orbax refuses zero-size arrays (e.g. a Brax pipeline state's ``act`` for a model without
    activations): store a one-element placeholder of the same dtype instead."""
    return jax.tree.map(lambda x: np.zeros((1,), np.asarray(x).dtype) if _empty(x) else x, tree)


def _abstract_storable(abstract: Any) -> Any:
    return jax.tree.map(lambda a: jax.ShapeDtypeStruct((1,), a.dtype) if _empty(a) else a, abstract)


def _unstorable(abstract: Any, tree: Any) -> Any:
    """Undo ``_storable``: zero-size leaves of ``abstract`` get back their empty arrays."""
    return jax.tree.map(lambda a, x: np.zeros(a.shape, a.dtype) if _empty(a) else x, abstract, tree)


def _static_dict(cfg: Config) -> dict[str, Any]:
    # every static option, the rule's included (flat, as config.json has them); through JSON so
    # tuples compare equal to the lists read back
    return json.loads(json.dumps(static_values(cfg.static)))


@functools.cache
def _ocp():
    # orbax: ~0.5 s on top of the training CLI's imports, needed only once a checkpoint is
    # written or read (not by --help or a configuration error), so imported on first use
    import orbax.checkpoint as ocp

    return ocp


def _checkpointer():
    ocp = _ocp()
    return ocp.Checkpointer(ocp.CompositeCheckpointHandler())


def _remove_partial(d: str) -> int:
    """Delete temporary directories left by interrupted writes; returns how many were found."""
    found = 0
    if os.path.isdir(d):
        for n in os.listdir(d):
            if not n.isdigit() and ".orbax-checkpoint-tmp" in n:
                found += 1
                shutil.rmtree(os.path.join(d, n), ignore_errors=True)
    return found


def _remove_partial_settled(d: str, quiet_s: float = 0.6, limit_s: float = 20.0) -> None:
    """After a failed save: orbax's pooled writer threads may still be finishing other items and
    recreate parts of the temporary directory, so clean up until none has appeared for
    ``quiet_s`` (at most ``limit_s``). Only plain-number directories count as checkpoints
    anyway; this keeps the directory tidy."""
    t_end = time.monotonic() + limit_s
    quiet_since = time.monotonic()
    while time.monotonic() < t_end:
        if _remove_partial(d):
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since >= quiet_s:
            return
        time.sleep(0.1)


def save(run_dir: str, state: Any, cfg: Config, update: int, host: dict | None = None,
         keep: int | None = None) -> str:
    """Write the checkpoint of ``state`` after ``update`` updates; keep the newest ``keep``
    (default ``cfg.keep_checkpoints``). Returns its path.

    Never call it with a non-finite state (the trainer's guard freezes failed seeds at their last
    good values). A failed write (disk full, ...) raises ``StorageError``; the earlier
    checkpoints are untouched (old ones are deleted only after the new one is complete).
    """
    ocp = _ocp()
    d = directory(run_dir)
    path = os.path.join(d, str(update))
    state = jax.device_get(state)
    rows = int(jax.tree.leaves(state)[0].shape[0])
    meta = {
        "format": FORMAT,
        "overlap_jax": __version__,
        "update": int(update),
        "env": cfg.static.env,
        "algo": cfg.static.algo,
        "rows": rows,
        "static": _static_dict(cfg),
        "digest": digest(state),
        "host": host or {},
        "config": to_dict(cfg),
    }
    prev = latest(run_dir)
    before = set(threading.enumerate())
    try:
        os.makedirs(d, exist_ok=True)
        _remove_partial(d)
        if os.path.exists(path):  # a stale copy of the same update (e.g. a resumed run redoing it)
            shutil.rmtree(path)
        _checkpointer().save(path, args=ocp.args.Composite(
            state=ocp.args.StandardSave(_storable(state)), meta=ocp.args.JsonSave(meta)))
    except Exception as e:  # orbax wraps OSError (ENOSPC, EIO) in its own errors
        # orbax writes items on background threads: let those of this save end before cleaning up,
        # or they would recreate parts of the temporary directory
        for t in set(threading.enumerate()) - before:
            try:
                t.join(timeout=30)
            except RuntimeError:  # listed while still starting: the settled clean-up covers it
                pass
        _remove_partial_settled(d)
        kept = f"checkpoint {prev} is intact" if prev is not None else "no earlier checkpoint exists"
        raise StorageError(f"could not write checkpoint {path}: {_reason(e)}; {kept}") from None
    for u in updates(run_dir)[:-(keep or cfg.keep_checkpoints)]:
        shutil.rmtree(os.path.join(d, str(u)), ignore_errors=True)
    return path


def _reason(e: BaseException) -> str:
    while e.__cause__ is not None or e.__context__ is not None:
        if isinstance(e, OSError):
            break
        e = e.__cause__ or e.__context__  # type: ignore[assignment]
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    msg = str(e).strip().splitlines()
    # tensorstore names the OS error at the end of a long message: lead with it
    code = re.search(r"os_error_code='?(\d+)", msg[0]) if msg else None
    head = f"{os.strerror(int(code.group(1)))} (" if code else ""
    return f"{head}{msg[0][:200]}{')' if code else ''}" if msg else type(e).__name__


def _path(run_dir: str, update: int | None) -> str:
    d = directory(run_dir)
    have = updates(run_dir)
    if not have:
        raise ConfigError(f"no checkpoint in {d} (a run writes RUN_DIR/checkpoints/<update>/ every "
                          "checkpoint_every updates and at the end)")
    if update is None:
        update = have[-1]
    elif update not in have:
        raise ConfigError(f"checkpoint {update} not found in {d}; available: {', '.join(map(str, have))}")
    return os.path.join(d, str(update))


def read_meta(run_dir: str, update: int | None = None) -> dict[str, Any]:
    """The JSON metadata of a checkpoint (the latest by default); cheap, no arrays read."""
    path = _path(run_dir, update)
    f = os.path.join(path, "meta", "metadata")
    try:
        with open(f) as fh:
            meta = json.load(fh)
        if not isinstance(meta, dict) or meta.get("format") != FORMAT or "static" not in meta:
            raise ValueError("unexpected content")
    except FileNotFoundError:
        raise ConfigError(f"checkpoint {path} is incomplete: {f} is missing") from None
    except (OSError, ValueError) as e:
        raise ConfigError(f"checkpoint {path} is corrupt: {f} is not overlap_jax checkpoint "
                          f"metadata (format {FORMAT}): {_reason(e)}") from None
    meta["path"] = path
    return meta


def check_compatible(meta: dict[str, Any], cfg: Config, rows: int | None = None) -> None:
    """``ConfigError`` unless the checkpoint was written by the same program as ``cfg``: every
    static field (env, algo, batch layout, networks, ...) equal, and ``rows`` rows if given."""
    mine = _static_dict(cfg)
    for key in ("env", "algo", "policy_hidden", "value_hidden", *mine):
        if meta["static"].get(key) != mine.get(key):
            raise ConfigError(f"checkpoint {meta['path']} was written for {key}={meta['static'].get(key)!r} "
                              f"but this run has {key}={mine.get(key)!r}; it cannot be loaded here")
    if rows is not None and meta["rows"] != rows:
        raise ConfigError(f"checkpoint {meta['path']} holds {meta['rows']} seeds/rows but this run "
                          f"has {rows}")


# What a checkpoint's recorded config holds besides the static fields: the program's inputs
INPUT_RECORD = ("hyper", "algo_hyper", "sweep", "program", "seed")


def check_same_inputs(meta: dict[str, Any], cfg: Config) -> None:
    """``ConfigError`` unless ``cfg``'s traced values, sweeps and seed are those the checkpoint was
    trained with (config.yaml edited by hand after the run started, e.g. its lr). Keys a
    checkpoint from an older version does not record are not compared."""
    saved, mine = meta.get("config"), to_dict(cfg)
    if not isinstance(saved, dict):
        return
    for part in (p for p in INPUT_RECORD if p in saved):
        a, b = saved[part], mine.get(part)
        if isinstance(a, dict) and isinstance(b, dict):
            bad = next((k for k in a if k in b and a[k] != b[k]), None)
            what = None if bad is None else (f"{part}.{bad}" if part != "hyper" else bad, a[bad], b[bad])
        else:
            what = None if a == b else (part, a, b)
        if what:
            key, was, now = what
            where = cfg.run_dir or os.path.dirname(os.path.dirname(meta["path"]))
            raise ConfigError(f"config.yaml of {where} no longer "
                              f"matches its checkpoint {meta['update']}: {key} is {now!r} there but the "
                              f"checkpoint was trained with {was!r} (edited by hand?); a resume continues "
                              f"the run as it was: restore {key}, or train a new run_dir with the new value")


def restore(run_dir: str, cfg: Config, abstract_state: Any, update: int | None = None
            ) -> tuple[Any, dict[str, Any]]:
    """Load a checkpoint (the latest by default) into the structure of ``abstract_state``
    (``jax.eval_shape`` of the vmapped init). Returns ``(state, meta)``; ``ConfigError`` on a
    missing, corrupt or incompatible checkpoint."""
    ocp = _ocp()
    meta = read_meta(run_dir, update)
    check_compatible(meta, cfg, int(jax.tree.leaves(abstract_state)[0].shape[0]))
    path = meta["path"]
    try:
        stored = _abstract_storable(abstract_state)
        out = _checkpointer().restore(path, args=ocp.args.Composite(
            state=ocp.args.StandardRestore(stored)))
        state = out.state
        # orbax restores a mismatched tree loosely: check structure, shapes and dtypes exactly
        ok = jax.tree.structure(state) == jax.tree.structure(abstract_state) and all(
            a.shape == b.shape and a.dtype == b.dtype
            for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(stored)))
        if ok:
            state = _unstorable(abstract_state, state)
    except Exception as e:
        raise ConfigError(f"checkpoint {path} is corrupt or unreadable: {_reason(e)}") from None
    if not ok:
        raise ConfigError(f"checkpoint {path} does not hold this run's train state (array shapes or "
                          f"structure differ)")
    if digest(state) != meta["digest"]:
        raise ConfigError(f"checkpoint {path} is corrupt: its arrays do not match the digest "
                          "recorded when it was written")
    return state, meta


__all__ = ["FORMAT", "SUBDIR", "check_compatible", "digest", "directory", "latest", "read_meta",
           "restore", "save", "updates"]
