"""Where the host loop's per-update metrics go: one ``Logger`` interface, several loggers.

``open_loggers(cfg.logger, run_dir, rows, METRIC_NAMES, EVAL_NAMES, config, hp_keys)`` returns
one ``Logger`` that fans each compiled chunk's metrics out to the loggers named:

- ``csv``          ``metrics.csv`` and ``eval.csv`` (``runs.MetricsWriter`` / ``runs.EvalWriter``).
                   Always on with a run directory, named or not: resume, ``--summarize`` and the
                   reports read these files;
- ``tensorboard``  tensorboardX event files under ``RUN_DIR/tb/<row>/`` (``overlap_jax.run.tblog``);
- ``wandb``        one Weights & Biases run per row, its files under ``RUN_DIR/wandb/``
                   (``WandbLogger``; the optional ``wandb`` package, ``pip install
                   'overlap_jax[wandb]'``; ``WANDB_MODE=offline`` writes them for a later
                   ``wandb sync``).

Every logger sees the same call per chunk::

    log.append(rows[a:b], first_update, batch_size, metrics, evals)

``rows`` are the ``rows.Row``s of the chunk, ``metrics[name]`` has shape [len(rows), K] for
updates ``first_update + 1 .. first_update + K`` and ``evals`` are the indices j < K of the
updates that carry an evaluation (``runs.eval_rows``). The step of every logger is the row's
env-step count, ``update * batch_size``. Without a run directory nothing is written (as
before: no CSV, no event files, no W&B runs). See docs/loggers.md.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import sys
from typing import Any, Iterable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from overlap_jax.run import runs, tblog
from overlap_jax.core.options import ConfigError
from overlap_jax.run.rows import Row, as_rows

LOGGERS = ("csv", "tensorboard", "wandb")

WANDB_MISSING = "logger=wandb needs the wandb package: pip install 'overlap_jax[wandb]'"
# wandb.init retries its server for 90 s by default (about 98 s without network): give up sooner
# unless wandb's own WANDB_INIT_TIMEOUT says otherwise
WANDB_INIT_TIMEOUT_S = 15.0
WANDB_PROJECT = "overlap_jax"  # the default project (WANDB_PROJECT in the environment wins)


@runtime_checkable
class Logger(Protocol):
    """What the host loop writes through, once per compiled chunk, and closes once at the end
    (also after an error)."""

    def append(self, rows: Sequence[Row], first_update: int, batch_size: int,
               metrics: Mapping[str, np.ndarray], evals: Sequence[int]) -> None: ...

    def close(self) -> None: ...


def logger_names(names: str | Iterable[str]) -> tuple[str, ...]:
    """``names`` (one name, or several; "csv,wandb" also accepted) checked against ``LOGGERS``,
    without repeats, in the order given. An unknown name is a one-line ``ConfigError``."""
    if isinstance(names, str):
        names = names.split(",")
    out: list[str] = []
    for n in names:
        n = str(n).strip()
        if n not in LOGGERS:
            raise ConfigError(f"unknown logger {n!r}; choose from {', '.join(LOGGERS)}")
        if n not in out:
            out.append(n)
    return tuple(out)


class Loggers:
    """The fan-out: ``append`` calls every logger in order (csv first); ``close`` closes every
    one even if one fails, then re-raises the first failure. Also a context manager."""

    def __init__(self, loggers: Sequence[Logger] = ()):
        self.loggers = list(loggers)

    def append(self, rows, first_update, batch_size, metrics, evals) -> None:
        for lg in self.loggers:
            lg.append(rows, first_update, batch_size, metrics, evals)

    def close(self) -> None:
        first: BaseException | None = None
        for lg in self.loggers:
            try:
                lg.close()
            except BaseException as e:  # noqa: BLE001 - close the others, then raise it
                first = first or e
        if first is not None:
            raise first

    def __bool__(self) -> bool:
        return bool(self.loggers)

    def __enter__(self) -> "Loggers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CsvLogger:
    """``metrics.csv`` (every update) and ``eval.csv`` (the evaluated ones): exactly the files
    ``runs.MetricsWriter`` and ``runs.EvalWriter`` write, appended all or nothing per chunk."""

    def __init__(self, run_dir: str, metric_names: Sequence[str], eval_names: Sequence[str],
                 hp_keys: Sequence[str] = ()):
        self.metrics = runs.MetricsWriter(run_dir, metric_names, hp_keys=hp_keys)
        self.evals = runs.EvalWriter(run_dir, eval_names, hp_keys=hp_keys)

    def append(self, rows, first_update, batch_size, metrics, evals) -> None:
        self.metrics.append(rows, first_update, batch_size, metrics)
        self.evals.append(rows, first_update, batch_size, metrics, evals)

    def close(self) -> None:  # every append is already on disk
        pass


def tb_row_names(rows: Sequence[Row]) -> list[str]:
    """TensorBoard's directory per row: ``seed_<k>`` while the seeds tell the rows apart (no
    traced sweep), else ``row_<i>_seed_<k>`` (``tblog.row_names``)."""
    seeds = [r.seed for r in rows]
    if len(set(seeds)) == len(seeds):
        return tblog.row_names(seeds)
    return tblog.row_names(seeds, [{"row": r.row, "seed": r.seed} for r in rows])


class TensorBoardLogger:
    """``tblog.TensorBoardLogger`` (one event directory per row under ``RUN_DIR/tb/``) behind the
    ``Logger`` interface: a chunk's rows find their writers by row index."""

    def __init__(self, run_dir: str, rows: Sequence[Row], metric_names: Sequence[str],
                 eval_names: Sequence[str] = (), names: Sequence[str] | None = None):
        rows = as_rows(rows)
        names = tb_row_names(rows) if names is None else list(names)
        self.tb = tblog.TensorBoardLogger(run_dir, names, metric_names, eval_names)
        self.index = {r.row: i for i, r in enumerate(rows)}

    def append(self, rows, first_update, batch_size, metrics, evals) -> None:
        rows = as_rows(rows)
        at = [self.index[r.row] for r in rows]
        if at == list(range(at[0], at[0] + len(at))):  # a contiguous chunk (the host loop's)
            self.tb.append(first_update, batch_size, metrics, evals, offset=at[0])
            return
        for i, w in enumerate(at):
            self.tb.append(first_update, batch_size, {n: np.asarray(v)[i:i + 1] for n, v in metrics.items()},
                           evals, offset=w)

    def close(self) -> None:
        self.tb.close()


def _plain(v: Any) -> Any:
    """A JSON-able copy of a swept value (numpy scalars and arrays, tuples)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (np.ndarray, list, tuple)):
        return [_plain(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    return v


def row_config(config: Mapping[str, Any], row: Row, hp_keys: Sequence[str] = ()) -> dict[str, Any]:
    """The W&B config of one row: the run's ``config`` with this row's ``row`` and ``seed``, and
    per swept key ``hp_<key>`` (the ``metrics.csv`` column) set to the row's value; where the
    key also sits in a section of the config (``hyper``, ``static``), the row's value replaces
    the run's default there, so that no field shows a value the row did not train with."""
    out = copy.deepcopy(dict(config))
    out["row"], out["seed"] = int(row.row), int(row.seed)
    for k in list(hp_keys) or list(row.hyper):
        if k not in row.hyper:
            continue
        v = _plain(row.hyper[k])
        out[f"hp_{k}"] = v
        for section in ("hyper", "static"):
            if isinstance(out.get(section), dict) and k in out[section]:
                out[section][k] = v
    return out


class WandbLogger:
    """One W&B run per row, ``<run_dir name>/row<i>-seed<k>``, all in one group (``group``, else
    the run directory's name) of ``project`` (else ``$WANDB_PROJECT``, else "overlap_jax"). In a
    static sweep's program directory (``config["program"]`` set) the name is
    ``<sweep dir>/<program dir>/row<i>-seed<k>`` and the default group the sweep directory's
    name, so that the programs' runs land in one group.
    Each update is one ``log`` call at step = env steps holding ``train/<metric>`` and, at
    evaluated updates, ``eval/<return_det...>`` (the tags of ``tblog``); the config is
    ``row_config``. The runs' files go under ``RUN_DIR/wandb/``; ``WANDB_MODE`` (online,
    offline, disabled) is wandb's own. ``resume=True`` continues the W&B runs whose ids
    ``RUN_DIR/wandb/run_ids.json`` holds; steps a run already has are not logged again."""

    IDS = "run_ids.json"

    def __init__(self, run_dir: str, rows: Sequence[Row], metric_names: Sequence[str],
                 eval_names: Sequence[str], config: Mapping[str, Any], hp_keys: Sequence[str] = (),
                 project: str | None = None, group: str | None = None, resume: bool = False):
        # Imported here, not at the top: wandb is optional (the "wandb" extra) and heavy (about
        # a second to import, and a service process), so only runs that log to W&B pay for it.
        try:
            import wandb
        except ImportError:
            raise ConfigError(WANDB_MISSING) from None
        self.wandb = wandb
        rows = as_rows(rows)
        self.metric_names, self.eval_names = list(metric_names), list(eval_names)
        base = os.path.basename(os.path.normpath(run_dir))
        if config.get("program"):  # a static sweep's program directory: group by the sweep
            sweep_dir = os.path.basename(os.path.dirname(os.path.normpath(run_dir)))
            group, base = group or sweep_dir, f"{sweep_dir}/{base}"
        self.dir = os.path.join(run_dir, "wandb")
        os.makedirs(self.dir, exist_ok=True)
        ids_path = os.path.join(self.dir, self.IDS)
        ids: dict[str, str] = {}
        if resume and os.path.exists(ids_path):
            with open(ids_path) as f:
                ids = json.load(f)
        project = project or os.environ.get("WANDB_PROJECT") or WANDB_PROJECT
        group = group or base
        self.runs: dict[int, Any] = {}
        self.floor: dict[int, int] = {}  # per row: steps below this are in the W&B run already
        timeout, said = _init_timeout(), io.StringIO()  # what wandb prints while it starts
        try:
            with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
                self._open(rows, ids, project, group, base, run_dir, config, hp_keys, timeout)
        except ConfigError:
            raise
        except Exception as e:  # noqa: BLE001 - wandb's errors (login, network) as one line
            with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
                self.close()
            if said.getvalue().strip():  # to RUN_DIR/error.log with the traceback, not the terminal
                e.add_note("wandb printed meanwhile:\n" + said.getvalue().rstrip())
            raise ConfigError(_start_error(e, timeout)) from None
        sys.stderr.write(said.getvalue())  # it started: what wandb said, as it would have
        runs.write_json(ids_path, ids)

    def _open(self, rows: Sequence[Row], ids: dict[str, str], project: str, group: str, base: str,
              run_dir: str, config: Mapping[str, Any], hp_keys: Sequence[str], timeout: float) -> None:
        """One W&B run per row (resumed where ``ids`` has its id), each trying for ``timeout`` s."""
        wandb = self.wandb
        for r in rows:
            rid = ids.get(str(r.row))
            run = wandb.init(
                project=project, group=group, name=f"{base}/row{r.row}-seed{r.seed}",
                job_type="train", dir=run_dir, config=row_config(config, r, hp_keys),
                id=rid, resume="allow" if rid else None,
                reinit="create_new",  # one run per row, all open at once (wandb >= 0.19.10)
                # console="off": the host loop's own lines stay as they are (no stdout capture)
                settings=wandb.Settings(console="off", quiet=True, init_timeout=timeout))
            self.runs[r.row] = run
            self.floor[r.row] = int(getattr(run, "starting_step", 0) or 0) if rid else 0
            ids[str(r.row)] = run.id

    def append(self, rows, first_update, batch_size, metrics, evals) -> None:
        rows = as_rows(rows)
        train = {n: np.asarray(metrics[n]) for n in self.metric_names}
        ev = {n: np.asarray(metrics[n]) for n in self.eval_names if n in metrics}
        k = next(iter(train.values())).shape[1]
        evals = {int(j) for j in evals}
        for i, r in enumerate(rows):
            run = self.runs[r.row]
            for j in range(k):
                u = first_update + j + 1
                step = u * batch_size
                if step < self.floor[r.row]:
                    continue
                data = {"update": u}
                data.update({f"train/{n}": float(a[i, j]) for n, a in train.items()})
                if j in evals:
                    data.update({f"eval/{n.removeprefix('eval_')}": float(a[i, j]) for n, a in ev.items()})
                run.log(data, step=step)

    def close(self) -> None:
        runs_, self.runs = list(self.runs.values()), {}
        for run in runs_:
            run.finish()


def _start_error(e: BaseException, timeout: float) -> str:
    """The one line for a ``wandb.init`` that failed: its first line, the timeout where it
    timed out, and what to do."""
    text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    hint = "or set WANDB_MODE=offline" if "wandb login" in text else \
        "log in with `wandb login`, or set WANDB_MODE=offline"
    limit = (f" within {timeout:g} s (WANDB_INIT_TIMEOUT=<seconds> waits longer)"
             if "timed out" in text.lower() else "")
    return f"logger=wandb could not start a W&B run{limit}: {text} ({hint})"


def _init_timeout() -> float:
    """Seconds ``wandb.init`` may try: ``$WANDB_INIT_TIMEOUT`` if set, else ``WANDB_INIT_TIMEOUT_S``."""
    try:
        return float(os.environ.get("WANDB_INIT_TIMEOUT") or WANDB_INIT_TIMEOUT_S)
    except ValueError:
        raise ConfigError(f"WANDB_INIT_TIMEOUT must be a number of seconds, got "
                          f"{os.environ['WANDB_INIT_TIMEOUT']!r}") from None


class InMemory:
    """Keeps every chunk's metrics in memory: ``arrays()`` gives name -> [rows, updates]
    (EVAL_NAMES NaN between evaluations), for in-process callers (``parity``, notebooks):
    ``train.run(cfg, loggers=[mem])``."""

    def __init__(self) -> None:
        self.chunks: dict[int, list[tuple[int, dict]]] = {}  # first row -> (first update, metrics)

    def append(self, rows, first_update, batch_size, metrics, evals) -> None:
        self.chunks.setdefault(as_rows(rows)[0].row, []).append(
            (first_update, {k: np.asarray(v) for k, v in metrics.items()}))

    def arrays(self) -> dict[str, np.ndarray]:
        spans = [sorted(c, key=lambda x: x[0]) for _, c in sorted(self.chunks.items())]
        if not spans:
            return {}
        return {k: np.concatenate([np.concatenate([m[k] for _, m in c], axis=1) for c in spans])
                for k in spans[0][0][1]}

    def close(self) -> None:
        pass


def open_loggers(names: str | Sequence[str], run_dir: str | None, rows: Sequence[Row],
                 metric_names: Sequence[str], eval_names: Sequence[str],
                 config: Mapping[str, Any], hp_keys: Sequence[str] = (),
                 project: str | None = None, group: str | None = None, *,
                 resume: bool = False, tb_names: Sequence[str] | None = None) -> Loggers:
    """The loggers ``names`` (``LOGGERS``; an unknown name is a one-line ``ConfigError``) for the
    run directory ``run_dir`` and its ``rows`` (all rows this process trains), as one
    ``Loggers`` fan-out; CSV always comes first. Without ``run_dir`` the fan-out is empty
    (false). ``config`` (``config.to_dict(cfg)``) and ``hp_keys`` (``rows.hp_keys(cfg)``) feed
    the CSV columns and the W&B configs; ``project`` / ``group`` the W&B runs; ``resume`` says
    the run continues from a checkpoint (W&B: the same runs); ``tb_names`` overrides the
    TensorBoard directory names (``tb_row_names``). If a logger fails to open, those already
    open are closed."""
    wanted = logger_names(names)
    if not run_dir:
        return Loggers()
    rows = as_rows(rows)
    out = Loggers([CsvLogger(run_dir, metric_names, eval_names, hp_keys)])
    try:
        if "tensorboard" in wanted:
            out.loggers.append(TensorBoardLogger(run_dir, rows, metric_names, eval_names, tb_names))
        if "wandb" in wanted:
            out.loggers.append(WandbLogger(run_dir, rows, metric_names, eval_names, config, hp_keys,
                                           project, group, resume))
    except BaseException:
        out.close()
        raise
    return out
