"""Options declared once (issue 22, item 4): every option's type, default, allowed values,
static/traced/host, sweepability, back-compat default and help come from one declaration (the
program's in ``overlap_jax/core/options.py``, an update rule's in its module, the host's in
``overlap_jax/run/schema.py``); validation, ``from_dict``, ``to_dict``, the sweepable sets and the
``--help`` listing are derived from them. Old run directories still load."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest
import yaml

from overlap_jax.run import checks, config, overrides as overrides_lib, resume, schema, sweep
from overlap_jax.core import options
from overlap_jax.core.rules import registry
from overlap_jax.envs import SOURCES

DATA = os.path.join(os.path.dirname(__file__), "data", "config_v0_1.yaml")
with open(DATA) as _f:
    V0_1 = yaml.safe_load(_f)


# ---- old run directories ------------------------------------------------------------------


@pytest.mark.parametrize("case", V0_1, ids=[c["name"] for c in V0_1])
def test_old_run_directory_reads_back(case, tmp_path):
    """config.yaml / config.json written before the options were declared once give the Config
    that ``config.load`` gives today for the same overrides."""
    want = config.load(case["overrides"])
    if "program_index" in case:
        want = sweep.programs(want)[case["program_index"]]
    d = str(tmp_path / "run")
    os.makedirs(d)
    with open(os.path.join(d, "config.yaml"), "w") as f:
        yaml.safe_dump(case["config_yaml"], f, sort_keys=False)
    with open(os.path.join(d, "config.json"), "w") as f:
        json.dump(case["config_json"], f)
    got = resume.read_run_config(d)
    assert got == dataclasses.replace(want, run_dir=d, overrides=got.overrides)
    assert got.overrides == tuple(case["config_yaml"].get("overrides") or ())
    # the static and traced values those files were written with, field for field; options
    # added since (ADDED_SINCE) take their declared defaults
    static = config.to_dict(got)["static"]
    assert {k: v for k, v in static.items() if k not in ADDED_SINCE} == case["config_json"]["static"]
    hyper = config.to_dict(got)["hyper"]
    assert {k: v for k, v in hyper.items() if k not in ADDED_SINCE} == case["config_json"]["hyper"]
    values = {**schema.static_values(got.static), **got.hyper.values()}
    for o in schema.OPTIONS:
        if o.name in ADDED_SINCE and o.name in values:  # (a rule's options: its programs' only)
            assert values[o.name] == o.default, o.name
    saved = config.from_saved(case["config_yaml"], case["config_json"].get("program"))
    assert saved == dataclasses.replace(want, overrides=saved.overrides)


# options declared after tests/data/config_v0_1.yaml was written (issue 23: trpo, btrpo_natural,
# adaptive beta's range); an old run directory gets their defaults
ADDED_SINCE = {"cg_iters", "line_search_steps", "beta_min", "beta_max", "max_kl", "max_h2", "cg_damping",
               "env_workers",  # issue 24: the host-env bridge's worker processes
               "truncation", "vf_clip",  # issue 34: PureJaxRL's conventions as options
               "distribution_mode", "num_levels", "start_level", "torso", "frame_pool",  # issue 38: Procgen, CNNs
               "core", "core_size", "sequence_length",  # issue 50: recurrent cores
               "update_rows"}  # issue 48: SGD gradients mapped over the rows


# ---- the derived sets and listings -------------------------------------------------------

# the hand-written tuples of config.py before the options were declared once
OLD_SWEEP_STATIC = (
    "env", "num_envs", "num_steps", "epochs", "minibatches", "total_steps",
    "network.policy_hidden", "network.value_hidden", "network.activation", "network.std_type",
    "network.init_std", "network.squash", "network.init", "env.backend", "env.episode_length",
    "env.reset_mode", "normalize_obs", "obs_norm_update", "unroll_length", "recompute_adv", "entropy", "anneal_lr",
    "adaptive_beta",
)
OLD_HYPER_FIELDS = ("lr", "clip_eps", "beta", "beta_target", "ent_coef", "vf_coef", "gamma", "gae_lambda",
                    "max_grad_norm", "reward_scale", "adam_eps")


def test_sweepable_sets_equal_the_old_hand_written_ones():
    """The derived sets are the old hand-written ones plus the options declared since: the
    program's own, and every registered rule's (the natural step's among them, from its module)."""
    def own(owner: str, rule: str) -> list[str]:
        return [o.sweep_key for o in schema.OPTIONS if o.owner == owner and o.rule == rule and o.sweep]

    assert sorted(own("static", "")) == sorted(OLD_SWEEP_STATIC + ("truncation", "env.distribution_mode",
                                                                   "env.num_levels", "env.start_level",
                                                                   "network.torso", "network.frame_pool",
                                                                   "network.core", "network.core_size",
                                                                   "sequence_length"))
    assert schema.SWEEP_STATIC == tuple(own("static", "")) + tuple(
        k for r in registry.RULES for k in own("static", r))
    assert len(set(schema.SWEEP_STATIC)) == len(schema.SWEEP_STATIC)
    assert schema.SWEEP_TRACED == schema.TRACED_NAMES
    assert [h for h in own("traced", "") if h not in ADDED_SINCE] == list(OLD_HYPER_FIELDS)
    assert schema.SWEEP_ALGO == "algo"
    assert (own("static", "natural"), own("traced", "natural")) == (
        ["cg_iters", "line_search_steps"], ["max_kl", "max_h2", "cg_damping"])
    assert not {o.name for o in schema.OPTIONS if o.rule} & {
        f.name for cls in (options.Static, options.Hyper) for f in dataclasses.fields(cls)}


def _yaml_leaves() -> dict:
    with open(os.path.join(schema.CONF_DIR, "config.yaml")) as f:
        d = yaml.safe_load(f)
    return {k: options.lookup(d, k)[1] for k in overrides_lib._leaves(d)}


def test_every_option_has_a_yaml_line_with_its_default_and_a_help():
    """Every option of the program, of every registered env source and rule and of the host has
    its line."""
    leaves = _yaml_leaves()
    owners = {"static": [options.Static] + [s.options for s in SOURCES.values()]
              + [r.static_options for r in registry.RULES.values()],
              "traced": [options.Hyper] + [r.traced_options for r in registry.RULES.values()],
              "host": [config.Config]}
    fields = {f.name: owner for owner, classes in owners.items() for cls in classes if cls is not None
              for f in dataclasses.fields(cls)}
    internal = {"static", "hyper", "sweep", "static_sweep", "program", "algo_hyper", "overrides", "raw",
                "algo_index", "rule", "env_options"}
    assert {o.name for o in schema.OPTIONS} == set(fields) - internal
    for o in schema.OPTIONS:
        assert o.yaml_key in leaves, f"{o.yaml_key} has no line in conf/config.yaml"
        assert options.convert_option(o, leaves[o.yaml_key]) == o.default, o.yaml_key
        assert o.help.strip() and "\n" not in o.help, o.name
        assert o.owner == fields[o.name], o.name
    # the YAML keys that are no option of a Config: train.py's resume=RUN_DIR
    assert set(leaves) - {o.yaml_key for o in schema.OPTIONS} == {"resume"}


def test_option_help_one_line_per_option():
    lines = overrides_lib.option_help().splitlines()
    assert len(lines) == 1 + len(schema.OPTIONS)
    assert lines[0].split()[:4] == ["key", "type", "default", "kind"]
    by_key = {ln.split()[0]: ln for ln in lines[1:]}
    assert "a positive integer" in by_key["num_envs"] and "static, sweepable" in by_key["num_envs"]
    assert "traced, sweepable" in by_key["lr"] and "a number > 0" in by_key["lr"]
    assert "one of gaussian, tanh_sample" in by_key["entropy"]
    assert "host" in by_key["logger"] and "csv, tensorboard, wandb" in by_key["logger"]
    assert by_key["env"].split()[1:3] == ["str", "cartpole"]
    assert "eval_every" in by_key and "sweepable" not in by_key["eval_every"]


# ---- an option is one declaration --------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Toy(options.Static):
    colour: str = options.opt("red", "a toy choice", allowed=("red", "blue"), sweep=True)
    depth: int | None = options.opt(None, "a toy integer", allowed=options.Range(2, 5), hint="levels")
    scale: float = options.opt(1.0, "a toy number", allowed=options.POSITIVE, compat=0.5, key="toy.scale")


def test_one_declaration_gives_validation_defaults_and_help():
    opts = options.options(_Toy, "static")
    new = {o.name: o for o in opts if o.name in ("colour", "depth", "scale")}
    assert [o.name for o in opts][:len(options.STATIC_OPTIONS)] == [o.name for o in options.STATIC_OPTIONS]
    colour, depth, scale = new["colour"], new["depth"], new["scale"]
    assert (colour.kind, depth.kind, depth.nullable, scale.kind) == ("str", "int", True, "float")
    assert colour.sweep_key == "colour" and scale.yaml_key == "toy.scale" and depth.sweep_key is None
    # from_dict's defaults: a mapping without the keys (an older config.yaml) gets the declared ones
    base = config.load([]).raw
    got = options.read_options(opts, base)
    assert (got["colour"], got["depth"], got["scale"]) == ("red", None, 0.5)
    got = options.read_options(opts, {**base, "colour": "blue", "depth": 3.0, "toy": {"scale": 2}})
    assert (got["colour"], got["depth"], got["scale"]) == ("blue", 3, 2.0)
    with pytest.raises(options.ConfigError, match=r"^depth must be an integer, got 'deep'$"):
        options.read_options(opts, {**base, "depth": "deep"})
    # validation
    toy = _Toy(**options.read_options(opts, base))
    for o in opts:
        options.check_option(o, getattr(toy, o.name))
    with pytest.raises(options.ConfigError, match=r"^colour must be one of red, blue, got 'green'$"):
        options.check_option(colour, "green")
    with pytest.raises(options.ConfigError, match=r"^depth must be an integer in \[2, 5\] \(levels\) or null, got 7$"):
        options.check_option(depth, 7)
    with pytest.raises(options.ConfigError, match=r"^toy.scale must be > 0, got -1"):
        options.check_option(scale, -1.0)
    # help
    lines = {ln.split()[0]: ln for ln in overrides_lib.option_help(opts).splitlines()}
    assert "a toy choice" in lines["colour"] and "one of red, blue" in lines["colour"]
    assert "int | null" in lines["depth"] and "static, sweepable" not in lines["depth"]
    assert "toy.scale" in lines


def test_an_option_needs_a_known_type():
    @dataclasses.dataclass(frozen=True)
    class Bad:
        x: dict = options.opt(None, "a mapping")

    with pytest.raises(TypeError, match="Bad.x"):
        options.options(Bad, "host")


# ---- round trips and values not allowed --------------------------------------------------


@pytest.mark.parametrize("overrides", [
    [], ["env=ant", "algo=btrpo", "beta=2.0", "logger=[wandb,tensorboard]", "wandb_project=p", "seeds=3",
         "memory_limit_mb=512", "updates_per_chunk=2", "env.episode_length=100", "eval_every=0"],
    ["conventions=brax", "num_steps=40", "network.policy_hidden=[32]", "overwrite=true"],
    ["sweep.algo=[ppo,bppo]", "algo_hyper.bppo.clip_eps=0.3"],
])
def test_from_dict_of_to_dict_round_trips(overrides):
    cfg = config.load(overrides)
    d = config.to_dict(cfg)
    assert json.loads(json.dumps(d)) == d  # JSON-able as it is
    back = config.from_dict(json.loads(json.dumps(d)))
    assert back == dataclasses.replace(cfg, sweep=(), static_sweep=(), overrides=())
    assert config.from_dict(cfg.raw) == dataclasses.replace(cfg, sweep=(), static_sweep=(), overrides=())


def test_logger_names_and_old_strings():
    assert config.load([]).logger == ("csv",)
    assert config.load(["logger=csv"]).logger == ("csv",)
    assert config.load(["logger=tensorboard"]).logger == ("csv", "tensorboard")
    assert config.load(["logger=[wandb,csv]"]).logger == ("csv", "wandb")
    assert config.load(["logger=[wandb,tensorboard]"]).logger == ("csv", "tensorboard", "wandb")
    raw = config.load([]).raw
    for old, want in (("csv", ("csv",)), ("tensorboard", ("csv", "tensorboard"))):  # config.yaml of 0.1
        assert config.from_dict({**raw, "logger": old}).logger == want
    assert config.to_dict(config.load(["logger=tensorboard"]))["logger"] == ["csv", "tensorboard"]
    cfg = config.load(["wandb_project=overlap", "wandb_group=g1"])
    assert (cfg.wandb_project, cfg.wandb_group) == ("overlap", "g1")
    assert not hasattr(cfg.static, "wandb_project")  # host side: not part of the program
    assert config.from_dict({k: v for k, v in raw.items() if not k.startswith("wandb")}).wandb_project is None


def _bad_value(o: options.Option):
    a = o.allowed
    if isinstance(a, tuple):
        return "not_a_choice"
    if isinstance(a, options.Range):
        if a.lo is not None:
            return (a.lo - 1) if o.kind == "int" else a.lo - 1.0
        return a.hi + 1
    raise AssertionError(o.name)


CHECKED = [o for o in schema.OPTIONS if isinstance(o.allowed, (tuple, options.Range))]


@pytest.mark.parametrize("o", CHECKED, ids=[o.yaml_key for o in CHECKED])
def test_a_value_not_allowed_is_one_line_naming_the_allowed(o):
    key = o.sweep if isinstance(o.sweep, str) else o.yaml_key
    bad = _bad_value(o)
    if o.kind == "names":
        bad = "[csv,not_a_choice]"
    with pytest.raises(config.ConfigError) as e:
        config.load([f"{key}={bad}"])
    msg = str(e.value)
    assert "\n" not in msg
    if isinstance(o.allowed, options.Range):
        assert o.yaml_key in msg and (o.allowed_text() in msg if o.kind == "int" else o.allowed.text() in msg), msg
    else:
        assert "not_a_choice" in msg and all(c in msg for c in o.allowed), msg


def test_validate_checks_a_config_built_in_code():
    cfg = config.load([])
    for static, msg in (({"num_envs": 2.0}, "num_envs must be a positive integer, got 2.0"),
                        ({"policy_hidden": (64, 0)}, "network.policy_hidden must be a list of positive integers"),
                        ({"squash": "none"}, "network.squash must be one of tanh, clip, got 'none'")):
        with pytest.raises(config.ConfigError, match=msg.replace("(", r"\(").replace(")", r"\)")):
            checks.validate(dataclasses.replace(cfg, static=dataclasses.replace(cfg.static, **static)))
    with pytest.raises(config.ConfigError, match="logger must be one of csv, tensorboard, wandb"):
        checks.validate(dataclasses.replace(cfg, logger=("csv", "mlflow")))
    with pytest.raises(config.ConfigError, match="gamma must be in"):
        checks.validate(dataclasses.replace(cfg, hyper=cfg.hyper.replace(gamma=2.0)))
