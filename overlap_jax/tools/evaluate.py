"""Evaluate (and render) a checkpoint: ``python -m overlap_jax.evaluate RUN_DIR [key=value ...]``.

    python -m overlap_jax.evaluate runs/cartpole-bppo-...                  latest checkpoint, 10 episodes
    python -m overlap_jax.evaluate RUN_DIR checkpoint=160 episodes=100     a chosen checkpoint
    python -m overlap_jax.evaluate RUN_DIR render=true render_seed=2       + a GIF of one episode

Keys: ``checkpoint`` (an update; default the latest), ``episodes`` (per seed and policy mode,
default 10), ``key`` (RNG seed of the evaluation episodes, default 0), ``render`` (true: also
write ``RUN_DIR/render_<update>_seed<row>.gif`` of one deterministic episode), ``render_seed``
(the seed row to render, 0-based, default 0).

Every row of the checkpoint (a seed, or grid point x seed of a sweep) plays ``episodes`` fresh
episodes with the deterministic policy (mode: argmax / Gaussian mean) and as many with the
stochastic one (``Trainer.evaluate``); the table and ``RUN_DIR/eval_<update>.json`` give mean
and std per row, with its seed and swept hyperparameters (and, for a sweep, per grid point).
A static sweep's RUN_DIR evaluates each program directory in turn (its own latest checkpoint).

Rendering: gymnax classic-control envs are drawn with Pillow (no GL needed). Brax and
Playground envs use MuJoCo's renderer (``MUJOCO_GL=egl`` on a GPU machine,
``MUJOCO_GL=osmesa`` on a CPU machine with OSMesa; each set when unset); without a working GL, Brax envs fall back to Brax's HTML viewer
(``render_*.html``). Errors are one line on stderr (exit code 2).
"""

from __future__ import annotations

import ctypes.util
import json
import os
import sys
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from PIL import Image, ImageDraw

from overlap_jax.run import checkpoint, devices, program, resume, rows as rows_lib, runs, sweep
from overlap_jax.core.options import ConfigError
from overlap_jax.run.overrides import check_unique, close_keys
from overlap_jax.run.schema import Config
from overlap_jax.envs import env_info, is_host
from overlap_jax.envs import host as envs_host
from overlap_jax.run.stats import iqm
from overlap_jax.core.trainer import Trainer

KEYS = ("checkpoint", "episodes", "key", "render", "render_seed")


def parse_args(argv: Sequence[str]) -> tuple[str, dict[str, Any]]:
    """``RUN_DIR key=value ...`` -> (run_dir, options); ``ConfigError`` for anything else."""
    pos = [a for a in argv if "=" not in a]
    if len(pos) != 1:
        raise ConfigError("usage: python -m overlap_jax.evaluate RUN_DIR [checkpoint=UPDATE] "
                          "[episodes=N] [key=SEED] [render=true] [render_seed=ROW]")
    opts: dict[str, Any] = {"checkpoint": None, "episodes": 10, "key": 0, "render": False,
                            "render_seed": 0}
    check_unique([a for a in argv if "=" in a])
    for a in argv:
        if "=" not in a:
            continue
        k, _, v = a.partition("=")
        if k not in KEYS:
            near = close_keys(k, KEYS)
            raise ConfigError(f"unknown key {k!r}" + (f" (did you mean {' or '.join(near)}?)" if near else "")
                              + f"; allowed: {', '.join(KEYS)}")
        opts[k] = yaml.safe_load(v)
    for k in ("checkpoint", "episodes", "key", "render_seed"):
        v = opts[k]
        if v is None and k == "checkpoint":
            continue
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if k == "episodes" else 0):
            raise ConfigError(f"{k} must be an integer >= {1 if k == 'episodes' else 0}, got {v!r}")
    if not isinstance(opts["render"], bool):
        raise ConfigError(f"render must be true or false, got {opts['render']!r}")
    return pos[0], opts


def load(run_dir: str, update: int | None = None):
    """(config, trainer, restored state, checkpoint metadata, rows) of a run directory; the
    state has one leading entry per row (a seed, or grid point x seed of a sweep)."""
    cfg = resume.read_run_config(run_dir, allowed=())
    rows = rows_lib.rows(cfg)
    trainer = Trainer(cfg.static)
    keys, hyper = rows_lib.row_inputs(cfg, rows)
    abstract = jax.eval_shape(jax.vmap(trainer.init), keys, hyper)
    state, meta = checkpoint.restore(run_dir, cfg, abstract, update)
    return cfg, trainer, state, meta, rows


def evaluate(trainer, state, episodes: int, key: int = 0) -> dict[str, np.ndarray]:
    """``Trainer.evaluate`` for every row of ``state`` (``program.evaluator``: sharded over the
    devices like training): arrays of shape [rows, episodes]."""
    rows = int(jax.tree.leaves(state)[0].shape[0])
    keys = jax.random.split(jax.random.PRNGKey(key), rows)
    fn = program.evaluator(trainer.static, episodes)
    size = -(-rows // jax.local_device_count()) * jax.local_device_count()
    args = devices.pad_rows((state.params, state.obs_stats, keys), size)
    res = devices.unpad(jax.device_get(fn(*args)), rows)
    return {name: np.asarray(v) for name, v in res._asdict().items()}


# ---- rendering -------------------------------------------------------------------------------


def episode(trainer, params, obs_stats, key, limit: int | None = None):
    """One deterministic episode of a single env: (stacked env states [T+1], rewards [T], the
    number of steps n until it terminated or hit the time limit). States after n are padding."""
    env = trainer.env.env
    limit = int(limit or trainer.env.max_episode_steps)
    k_reset, k_step = jax.random.split(key)
    s0, obs0 = env.reset(k_reset)

    def step(carry, t):
        s, obs, alive, n, core = carry  # core: a recurrent actor's state (None: feed-forward)
        action, core = trainer.act_step(params, obs_stats, obs[None].astype(jnp.float32), core)
        s2, obs2, r, term = env.step(jax.random.fold_in(k_step, t), s, action[0])
        return (s2, obs2.astype(jnp.float32), alive & ~term, n + alive.astype(jnp.int32), core), (s2, r * alive)

    carry = (s0, obs0.astype(jnp.float32), jnp.ones((), bool), jnp.zeros((), jnp.int32), trainer.actor_state(1))
    (_, _, _, n, _), (states, rewards) = jax.lax.scan(step, carry, jnp.arange(limit))
    states = jax.tree.map(lambda a, b: jnp.concatenate([jnp.asarray(a, b.dtype)[None], b]), s0, states)
    return states, rewards, n


# the gymnax envs ``_draw_classic`` draws
DRAWN = ("cartpole", "mountain_car_continuous", "frozen_lake", "memory_chain")


def check_render(cfg: Config, row: int) -> None:
    """``ConfigError`` (one line) before anything is evaluated when ``render=true`` cannot
    render ``cfg``'s env (host envs; gymnax envs other than ``DRAWN``) or ``row`` is no seed row
    (before, the evaluation ran first and its result was not written)."""
    env, source = cfg.static.env, env_info(cfg.static.env).source
    if is_host(env):
        raise ConfigError(f"render=true: rendering is not implemented for host envs (env={env}); "
                          "evaluate without render")
    if source == "gymnax" and env not in DRAWN:
        raise ConfigError(f"render=true: rendering is not implemented for env={env} (gymnax envs drawn: "
                          f"{', '.join(DRAWN)}); evaluate without render")
    rows = len(rows_lib.rows(cfg))
    if not 0 <= row < rows:
        raise ConfigError(f"render_seed={row} is not a seed row of this run (rows 0..{rows - 1})")


def _draw_classic(env_name: str, states, n: int, rewards) -> list:
    w, h = 400, 260
    frames = []
    for t in range(n + 1):
        s = {k: np.asarray(v)[t] for k, v in vars(states).items()}
        img = Image.new("RGB", (w, h), "white")
        d = ImageDraw.Draw(img)
        if env_name == "cartpole":
            ground = 190
            d.line([(0, ground), (w, ground)], fill="black", width=2)
            cx = w / 2 + float(s["x"]) * (w / 4.8)  # the track is [-2.4, 2.4]
            d.rectangle([cx - 25, ground - 15, cx + 25, ground + 15], fill=(60, 60, 60))
            th, length = float(s["theta"]), 100
            d.line([(cx, ground - 15), (cx + length * np.sin(th), ground - 15 - length * np.cos(th))],
                   fill=(200, 120, 60), width=8)
        elif env_name == "mountain_car_continuous":
            xs = np.linspace(-1.2, 0.6, 200)
            px = lambda x: (x + 1.2) / 1.8 * (w - 20) + 10  # noqa: E731
            py = lambda x: h - 20 - (np.sin(3 * x) * 0.45 + 0.55) * (h - 60)  # noqa: E731
            d.line([(px(x), py(x)) for x in xs], fill="black", width=2)
            d.line([(px(0.45), py(0.45)), (px(0.45), py(0.45) - 30)], fill="green", width=3)
            p = float(s["position"])
            d.ellipse([px(p) - 8, py(p) - 16, px(p) + 8, py(p)], fill=(200, 60, 60))
        elif env_name == "frozen_lake":
            pos = np.asarray(s["position"]).reshape(-1)
            r, c = divmod(int(pos[0]), 4) if pos.size == 1 else (int(pos[0]), int(pos[1]))
            cell = 50
            for i in range(4):
                for j in range(4):
                    d.rectangle([j * cell + 10, i * cell + 10, (j + 1) * cell + 10, (i + 1) * cell + 10],
                                outline="black", fill=(200, 225, 255))
            d.ellipse([c * cell + 20, r * cell + 20, c * cell + 50, r * cell + 50], fill=(200, 60, 60))
        elif env_name == "memory_chain":  # the chain's steps, the agent at its step; the bit it must recall
            cell, pos = 50, int(s["time"])
            for j in range(max(n, 1)):
                d.rectangle([j * cell + 20, 100, (j + 1) * cell + 20, 150], outline="black",
                            fill=(255, 230, 180) if j == pos else (235, 235, 235))
            bit = int(np.asarray(s["context"]).reshape(-1)[0])
            d.text((20, 170), f"context bit {bit} (shown at the start only); "
                   f"correct so far {int(s['total_perfect'])}", fill="black")
        else:
            raise ConfigError(f"rendering is not implemented for env={env_name}")
        d.text((8, 8), f"{env_name}  t={t}  return={float(np.sum(rewards[:t])):.1f}", fill="black")
        frames.append(img)
    return frames


def _save_gif(frames: list, path: str, fps: int = 30) -> None:
    frames = [f if isinstance(f, Image.Image) else Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    tmp = path + ".tmp.gif"
    try:
        frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
        os.replace(tmp, path)
    except OSError as e:
        raise runs.StorageError(f"could not write {path}: {e.strerror or e}") from None


def render(cfg: Config, trainer, state, row: int, update: int, run_dir: str, key: int = 0) -> dict:
    """Write one deterministic episode of seed row ``row``; returns {path, frames, return}."""
    rows = int(jax.tree.leaves(state)[0].shape[0])
    if not 0 <= row < rows:
        raise ConfigError(f"render_seed={row} is not a seed row of this run (rows 0..{rows - 1})")
    pick = jax.tree.map(lambda x: x[row], state)
    states, rewards, n = jax.jit(lambda p, s, k: episode(trainer, p, s, k))(
        pick.params, pick.obs_stats, jax.random.PRNGKey(key))
    n, rewards = int(n), np.asarray(rewards)
    base = os.path.join(run_dir, f"render_{update}_seed{row}")
    source, env_name = env_info(cfg.static.env).source, cfg.static.env
    host = jax.device_get(states)  # slice on the host: per-step device slicing runs op by op
    if source == "gymnax":
        frames = _draw_classic(env_name, host, n, rewards)
        _save_gif(frames, base + ".gif")
        return {"path": base + ".gif", "frames": len(frames), "return": float(rewards[:n].sum())}
    seq = [jax.tree.map(lambda x: x[t], host) for t in range(n + 1)]
    env = trainer.env.env._env
    pipeline = [s.pipeline_state for s in seq] if source == "brax" else seq
    try:
        frames = env.render(pipeline, height=240, width=320)
        _save_gif(frames, base + ".gif")
        return {"path": base + ".gif", "frames": len(frames), "return": float(rewards[:n].sum())}
    except runs.StorageError:
        raise
    except Exception as e:  # no OpenGL context (MUJOCO_GL), missing renderer, ...
        gl_error = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if source != "brax":
            raise ConfigError(f"MuJoCo rendering failed ({gl_error}); it needs OpenGL: MUJOCO_GL=egl on "
                              "a GPU machine or MUJOCO_GL=osmesa on CPU") from None
    from brax.io import html

    text = html.render(env.sys, pipeline)
    runs.write_text(base + ".html", text)
    return {"path": base + ".html", "frames": len(pipeline), "return": float(rewards[:n].sum()),
            "note": f"MuJoCo renderer unavailable ({gl_error}); wrote Brax's HTML viewer instead"}


# ---- command line ----------------------------------------------------------------------------


def osmesa_available() -> bool:
    """libOSMesa is installed and PyOpenGL is not pinned to another platform (MuJoCo's OSMesa
    backend refuses to import then)."""
    return bool(ctypes.util.find_library("OSMesa")) and os.environ.get("PYOPENGL_PLATFORM", "osmesa") == "osmesa"


def _default_gl() -> None:
    """MUJOCO_GL must be set before MuJoCo is imported: EGL on a GPU machine, OSMesa on a CPU
    machine where libOSMesa is installed (Debian: ``apt-get install libosmesa6``; naming a
    missing backend breaks ``import mujoco`` itself, so it is only chosen when found). A value
    the user set is kept; without GL the Brax HTML fallback applies."""
    if "MUJOCO_GL" not in os.environ:
        if jax.devices()[0].platform == "gpu":
            os.environ["MUJOCO_GL"] = "egl"
        elif osmesa_available():
            os.environ["MUJOCO_GL"] = "osmesa"


def _log_table(res: dict[str, np.ndarray], rows, hp: Sequence[str], trained, failed: dict, log) -> None:
    """One line per row: seed, swept values, mean ± std per mode, and (where it applies) the
    updates it trained and whether the NaN/Inf guard stopped it."""
    log(f"{'row':>6} | {'seed':>5} | " + "".join(f"{h:>10} | " for h in hp)
        + f"{'deterministic':>20} | {'stochastic':>20} | {'length det':>10}"
        + (f" | {'updates':>7}" if trained else "") + (" | status" if failed else ""))
    for i, r in enumerate(rows):
        rd, rs = res["return_det"][i], res["return_stoch"][i]
        f = failed.get(r.row)
        status = (f" | failed at update {f['update']} (frozen after {f['update'] - 1}; left out of the IQM)"
                  if f else " | ok") if failed else ""
        log(f"{r.row:>6} | {r.seed:>5} | " + "".join(f"{rows_lib.hp_text(r.hyper[h]):>10} | " for h in hp)
            + f"{rd.mean():>10.1f} ± {rd.std():<7.1f} | {rs.mean():>10.1f} ± {rs.std():<7.1f} | "
            f"{res['length_det'][i].mean():>10.1f}" + (f" | {trained[i]:>7}" if trained else "") + status)


def evaluate_run(run_dir: str, opts: dict[str, Any], log=print) -> dict[str, Any]:
    """Evaluate (and render) one run directory's checkpoint: the per-row table on ``log`` and
    ``RUN_DIR/eval_<update>.json``; returns what was written."""
    if opts["render"]:
        check_render(resume.read_run_config(run_dir, allowed=()), opts["render_seed"])
    cfg, trainer, state, meta, rows = load(run_dir, opts["checkpoint"])
    update = meta["update"]
    try:
        res = evaluate(trainer, state, opts["episodes"], opts["key"])
    except Exception as e:
        failure = envs_host.take_failure() if trainer.env.host else None  # JAX's error names no cause
        if failure is None:
            raise
        raise runs.RunError(f"{failure} while evaluating {cfg.static.env}; nothing was written") from e
    trained = meta["host"].get("row_updates")  # per row; rows of a later memory span may have 0
    # rows the NaN/Inf guard stopped: evaluated at their frozen state, marked, left out of IQMs
    failed = {int(k): f for k, f in meta["host"].get("failures", {}).items()}
    log(f"{run_dir}: checkpoint {update}, {opts['episodes']} episodes per row and mode")
    _log_table(res, rows, rows_lib.hp_keys(cfg), trained, failed, log)
    ok = np.array([r.row not in failed for r in rows], bool)
    out = {
        "run_dir": run_dir, "checkpoint": update, "episodes": opts["episodes"], "key": opts["key"],
        "seeds": [r.seed for r in rows],
        "rows": rows_lib.row_records(rows),
        "row_updates": trained,
        "failed_rows": sorted(failed),
        **{k: v.tolist() for k, v in res.items()},
        **{f"{k}_mean": v.mean(axis=1).tolist() for k, v in res.items()},
        **{f"{k}_std": v.std(axis=1).tolist() for k, v in res.items()},
        **{f"{k}_iqm": iqm(res[k].mean(axis=1)[ok]) if ok.any() else None
           for k in ("return_det", "return_stoch")},
    }
    if cfg.sweep or cfg.program:
        out["grid"] = rows_lib.grid_summary(rows, res["return_det"].mean(axis=1), failed=set(failed))
    path = os.path.join(run_dir, f"eval_{update}.json")
    runs.write_text(path, json.dumps(out, indent=2))  # before rendering: a render failure keeps it
    log(f"wrote {path}")
    if opts["render"]:
        out["render"] = render(cfg, trainer, state, opts["render_seed"], update, run_dir, opts["key"])
        log(f"rendered row {opts['render_seed']}: {out['render']['path']} "
            f"({out['render']['frames']} frames, return {out['render']['return']:.1f})")
        if "note" in out["render"]:
            log(out["render"]["note"])
        runs.write_text(path, json.dumps(out, indent=2))
    return out


def program_dirs(run_dir: str) -> list[str]:
    """The program directories of a static sweep's RUN_DIR (from its sweep.json, else its
    config.yaml's sweep), or ``[run_dir]`` for a plain run or traced sweep."""
    path = os.path.join(run_dir, "sweep.json")
    if os.path.isfile(path):
        try:
            with open(path) as f:
                return [os.path.join(run_dir, p["dir"]) for p in json.load(f)["programs"]]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ConfigError(f"{path} is not a readable sweep record: {e}") from None
    cfg = resume.read_run_config(run_dir, allowed=())
    if not cfg.static_sweep:
        return [run_dir]
    subs = [os.path.join(run_dir, sweep.program_dirname(i, p.program))
            for i, p in enumerate(sweep.programs(cfg))]
    return [s for s in subs if os.path.isdir(s)]


def main(argv: Sequence[str] | None = None, log=print) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0

    def body(edge: runs.Boundary) -> None:
        run_dir, opts = parse_args(argv)
        if opts["render"]:
            _default_gl()
        dirs = program_dirs(run_dir)
        edge.run_dir = run_dir  # an overlap_jax run directory: error.log may go there
        for d in dirs:  # one for a plain run or a traced sweep; each program of a static sweep
            if len(dirs) > 1:
                log(f"--- program {os.path.basename(d)}")
            evaluate_run(d, opts, log)

    return runs.cli_exit(body)


if __name__ == "__main__":
    sys.exit(main())
