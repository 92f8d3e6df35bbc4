"""An env source is a plug-in (``overlap_jax/envs/source.py``): a toy source defined and registered
here, in the test alone, is named ``toy:<id>``, composes without a conf/env/source/toy.yaml, and
trains through the command line's path; its own options are read, checked and listed as
Procgen's are."""

from __future__ import annotations

import csv
import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax import envs
from overlap_jax.core import options
from overlap_jax.core.options import ConfigError
from overlap_jax.envs.base import Env, EnvSpec
from overlap_jax.envs.source import Bounds, Source, option
from overlap_jax.run import config, overrides as overrides_lib
from overlap_jax.run import train as train_cli

from conftest import TINY_NET, load


class Reach(Env):
    """A line; the agent starts at 0, the target is at +size or -size (seen in the observation).
    Actions: 0 left, 1 right; reward 1 on reaching the target (the episode ends), -0.05 a step
    otherwise. Going the right way scores 1 - 0.05 (size - 1); the wrong way, -0.05 per step."""

    default_reset_mode = "fresh"

    def __init__(self, size: int, name: str):
        self.size = size
        self.spec = EnvSpec(name, 2, True, 2, 4 * size)

    def _obs(self, pos, target):
        return jnp.stack([pos, target]).astype(jnp.float32) / self.size

    def reset(self, key):
        target = jnp.where(jax.random.bernoulli(key), self.size, -self.size).astype(jnp.int32)
        pos = jnp.int32(0)
        return (pos, target), self._obs(pos, target)

    def step(self, key, state, action):
        pos, target = state
        pos = pos + jnp.where(jnp.reshape(action, ()) == 1, 1, -1).astype(jnp.int32)
        done = pos == target
        return (pos, target), self._obs(pos, target), jnp.where(done, 1.0, -0.05), done


@dataclasses.dataclass(frozen=True)
class ToyOptions:
    size: int | None = option(None, "toy: the target's distance; null: 3", key="env.size",
                              allowed=Bounds(1), hint="steps")


class Toy(Source):
    name = "toy"
    what = "a test's 1-D reach-the-target env (JAX)"
    options = ToyOptions

    def ids(self) -> list[str]:
        return ["reach", "broken"]

    def supported(self, env_id: str) -> None:
        if env_id == "broken":
            raise ValueError("toy env 'broken' is not supported: it is offered to be refused")

    def spaces(self, env_id: str) -> tuple[bool, tuple[int, ...]]:
        return True, ()

    def make_vec(self, env_id, num_envs, *, name, backend=None, episode_length=None, reset_mode=None,
                 workers=0, options=None):
        size = (options or ToyOptions()).size or 3
        return envs.VecEnv(Reach(size, name), num_envs, reset_mode, episode_length)

    def make_env(self, env_id, *, name, backend, episode_length):
        return Reach(3, name)


@pytest.fixture
def toy():
    """The toy source, registered for the test only (as a source module's last line would)."""
    envs.register(Toy())
    yield
    envs.unregister("toy")
    options.source_options.cache_clear()


def test_a_registered_source_trains_through_the_command_line(toy, tmp_path, capsys):
    """env=toy:reach composes with config.yaml's defaults (no conf/env/source/toy.yaml), trains
    through ``python -m overlap_jax.train``'s main into a run directory, and its policy learns:
    the training episodes' mean return goes from the random policy's (below 0.2) to near the
    optimum 0.9 (the wrong way scores -0.6), every metric finite."""
    d = tmp_path / "run"
    rc = train_cli.main(["env=toy:reach", "seeds=2", "num_envs=16", "num_steps=32", "epochs=4",
                         "minibatches=4", "total_steps=24576", "lr=3e-3", "eval_every=0", "progress=false",
                         *TINY_NET, f"run_dir={d}"])
    assert rc == 0, capsys.readouterr().err
    saved = json.loads((d / "config.json").read_text())
    assert saved["static"]["env"] == "toy:reach" and saved["static"]["size"] is None
    with open(d / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    updates = 24576 // (16 * 32)
    by_seed = {}
    for r in rows:
        by_seed.setdefault(r["seed"], []).append(r)
    assert len(by_seed) == 2 and all(len(v) == updates for v in by_seed.values())
    for seed_rows in by_seed.values():
        ret = np.array([float(r["episode_return"]) for r in seed_rows])
        assert np.all(np.isfinite(ret)) and ret[0] < 0.2 and ret[-3:].mean() > 0.7, ret
        for k, v in seed_rows[-1].items():
            try:
                x = float(v)
            except ValueError:
                continue
            assert np.isfinite(x) or k.startswith("eval_"), k


def test_a_sources_options_are_read_checked_listed_and_kept_to_its_envs(toy):
    """The toy source's option: in --help under its source, read into Static.env_options (the
    trainer's env gets it), checked by its declaration, refused for another source's env, and
    an id the source offers but refuses is one line."""
    base = load("env=toy:reach", *TINY_NET).raw
    assert load("env=toy:reach").static.env_options == ToyOptions()
    cfg = config.from_dict({**base, "env": {**base["env"], "size": 5}})
    assert cfg.static.env_options == ToyOptions(5)
    assert config.from_dict(config.to_dict(cfg)).static == cfg.static
    env = envs.make_vec_env("toy:reach", 2, options=cfg.static.env_options)
    assert env.env.size == 5 and env.spec.max_episode_steps == 20
    line = next(ln for ln in overrides_lib.option_help().splitlines() if ln.startswith("env.size"))
    assert "(toy source)" in line and "a positive integer (steps) or null" in line
    with pytest.raises(ConfigError, match=r"^env.size must be a positive integer \(steps\) or null, got 0$"):
        config.from_dict({**base, "env": {**base["env"], "size": 0}})
    cart = load("env=cartpole").raw
    with pytest.raises(ConfigError, match="^env.size applies to toy envs; cartpole is a gymnax env: leave it null$"):
        config.from_dict({**cart, "env": {**cart["env"], "size": 4}})
    with pytest.raises(ConfigError, match="toy env 'broken' is not supported"):
        load("env=toy:broken")
    assert envs.env_info("toy:reach").source == "toy" and not envs.is_host("toy:reach")


def test_every_package_source_is_registered_and_names_its_own():
    """The package's six sources, in their listing's order, each from its own module."""
    assert list(envs.SOURCES) == ["gymnax", "brax", "playground", "gymnasium", "procgen", "envpool"]
    for name, s in envs.SOURCES.items():
        assert s.name == name and type(s).__module__ == f"overlap_jax.envs.{name}" and s.what
    assert [o.yaml_key for o in options.all_source_options()] == [
        "env.distribution_mode", "env.num_levels", "env.start_level"]
