"""The update-rule seam (overlap_jax/core/rules/): a rule is one module that declares its options,
checks and capabilities and registers itself; named by a surrogate row, it trains through the
unchanged config, trainer and host loop. The toy rule below lives in this file only."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from flax import struct

from overlap_jax.run import config, loggers, overrides as overrides_lib, rows, train
from overlap_jax.core import surrogates
from overlap_jax.core.networks import ActionHead
from overlap_jax.core.options import AT_LEAST_1, POSITIVE, ConfigError, opt, require
from overlap_jax.core.rules import registry
from overlap_jax.core.rules.base import Batch, Rule, RuleMetrics
from overlap_jax.core.rules.losses import policy_terms, value_loss
from overlap_jax.core.surrogates import ALGOS, Surrogate
from overlap_jax.core.trainer import EVAL_NAMES, METRIC_NAMES, Trainer, make_train

from conftest import TINY_NET, load
from helpers import assert_trees_close

# 2 updates of 4 envs x 16 steps, no evaluation: one small program
TOY = ("env=cartpole", "algo=ppo", "num_envs=4", "num_steps=16", "total_steps=128", "eval_every=0",
       *TINY_NET)


# ---- a toy rule with options of its own: everything a new rule module holds ------------------


@dataclasses.dataclass(frozen=True)
class ToyStatic:
    toy_repeats: int = opt(1, "toy: gradient steps per update", sweep=True, allowed=AT_LEAST_1)


@struct.dataclass
class ToyTraced:
    toy_scale: Any = opt(1.0, "toy: the step is toy_scale * lr * gradient", sweep=True, allowed=POSITIVE)


def _small_step(static, hyper) -> None:
    require(hyper.rule.toy_scale * hyper.lr < 1.0,
            f"toy_scale * lr must be < 1, got {hyper.rule.toy_scale} * {hyper.lr}")


class OneStepGD(Rule):
    """``toy_repeats`` plain gradient steps of the whole batch's loss, params - toy_scale * lr *
    grad, no optimiser state but a step counter, and one metric of its own."""

    name = "toy_gd"
    title = "the toy gradient step"
    static_options = ToyStatic
    traced_options = ToyTraced
    checks = (_small_step,)
    metric_names = ("toy_steps",)

    def init(self, params, hyper):
        return jnp.zeros((), jnp.int32)

    def loss(self, params, data: Batch, hyper, beta):
        dist_params, value = self.model.apply(params, data.obs)
        pl, ent = policy_terms(self.model, dist_params, data.action, data.logp, data.dist_params,
                               data.adv, hyper, beta)
        vl = value_loss(value, data.target)
        return pl + hyper.vf_coef * vl - hyper.ent_coef * ent, (pl, vl, ent)

    def step(self, params, opt_state, data, hyper, beta, lr, key):
        scale = self.traced(hyper).toy_scale
        for _ in range(self.options.toy_repeats):
            (_, (pl, vl, ent)), grads = jax.value_and_grad(self.loss, has_aux=True)(params, data, hyper, beta)
            params = jax.tree.map(lambda p, g: p - scale * lr * g, params, grads)
        steps = opt_state + 1
        return params, steps, RuleMetrics(pl, vl, ent, optax.tree.norm(grads),
                                          {"toy_steps": steps.astype(jnp.float32)})


@pytest.fixture
def toy_rule(monkeypatch):
    """``algo=toy``: PPO's clipped ratio optimised by ``OneStepGD``, registered for the test only
    (as a rule module's last line and a table row would)."""
    monkeypatch.setattr(registry, "RULES", dict(registry.RULES))
    registry.register(OneStepGD)
    monkeypatch.setitem(ALGOS, "toy", Surrogate("ratio_clip", rule="toy_gd", paper_name="toy"))
    return {**load(*TOY).raw, "algo": "toy"}  # the YAML a conf/algo/toy.yaml would compose


def test_a_registered_rule_with_its_own_options_trains_through_the_trainer(toy_rule):
    """The config reads the toy rule's options (its own defaults where the YAML has no line),
    make_train builds the rule from the table row and trains with it: its optimiser state (a
    counter) is the TrainState's, its metric is reported after METRIC_NAMES, and one update is
    exactly collect -> prepare -> ``toy_repeats`` steps of toy_scale * lr (what the trainer
    hard-coding MinibatchSGD, with Adam, epochs and minibatches, would not give)."""
    cfg = config.from_dict({**toy_rule, "toy_scale": 0.5, "toy_repeats": 2})
    assert (cfg.static.rule, cfg.hyper.rule) == (ToyStatic(2), ToyTraced(0.5))
    assert config.from_dict(toy_rule).hyper.rule == ToyTraced(1.0)  # no line: the declared default
    assert config.to_dict(cfg)["hyper"]["toy_scale"] == 0.5 and config.to_dict(cfg)["static"]["toy_repeats"] == 2
    assert config.from_dict(config.to_dict(cfg)) == dataclasses.replace(cfg, overrides=())
    static, hyper = cfg.static, cfg.hyper.as_arrays()
    train_fn = make_train(cfg)
    tr = train_fn.trainer
    assert type(tr.rule) is OneStepGD and tr.rule.options == ToyStatic(2)
    assert tr.metric_names == METRIC_NAMES + ("toy_steps",)
    state, m = jax.jit(train_fn)(jax.random.PRNGKey(0))
    assert set(m) == set(tr.metric_names)  # (a jitted dict comes back in key order)
    assert int(state.opt_state) == static.num_updates == 2
    np.testing.assert_array_equal(np.asarray(m["toy_steps"]), [1.0, 2.0])
    assert all(np.all(np.isfinite(np.asarray(v))) for v in m.values())
    assert not np.any(np.asarray(m["nonfinite"]))

    def by_hand(st):
        _, k_roll, _ = jax.random.split(st.key, 3)
        env_state, traj, batch, nv, _ = tr.collect(st.params, st.obs_stats, st.env_state, k_roll, hyper)
        data, _, _ = tr.prepare(st.obs_stats, env_state, traj, batch, nv, hyper)
        params = st.params
        for _ in range(2):
            grads = jax.grad(lambda p: tr.rule.loss(p, data, hyper, st.beta)[0])(params)
            params = jax.tree.map(lambda p, g: p - 0.5 * hyper.lr * g, params, grads)
        return params

    state0 = jax.jit(tr.init)(jax.random.PRNGKey(1), hyper)
    got, want = jax.jit(lambda st: (tr.update(st, hyper)[0].params, by_hand(st)))(state0)
    assert_trees_close(got, want)


def test_a_rules_traced_option_is_swept_in_one_program_and_checked(toy_rule):
    """``sweep.toy_scale=[...]`` is rows of one vmapped program like any traced key (each row the
    run trained alone with that value), through the host loop too; a value its declaration does
    not allow, or that the rule's own check refuses, is one line before anything compiles."""
    cfg = config.from_saved({**toy_rule, "seeds": 1, "progress": False, "sweep": {"toy_scale": [0.5, 2.0]}})
    assert [r.hyper for r in rows.rows(cfg)] == [{"toy_scale": 0.5}, {"toy_scale": 2.0}]
    keys, hyper = rows.row_inputs(cfg, rows.rows(cfg))
    np.testing.assert_array_equal(np.asarray(hyper.rule.toy_scale), [0.5, 2.0])
    _, m = jax.jit(jax.vmap(make_train(cfg)))(keys, hyper)
    alone = config.from_dict({**toy_rule, "seeds": 1, "toy_scale": 2.0})
    _, m2 = jax.jit(make_train(alone))(keys[1])
    assert_trees_close(m["value_loss"][1], m2["value_loss"])
    assert not np.allclose(np.asarray(m["value_loss"][0]), np.asarray(m["value_loss"][1]))
    mem = loggers.InMemory()
    summary = train.run(cfg, None, log=lambda *_: None, loggers=[mem])
    np.testing.assert_array_equal(mem.arrays()["toy_steps"], [[1.0, 2.0], [1.0, 2.0]])
    assert summary["scored_rows"] == 2
    with pytest.raises(ConfigError, match=r"^sweep.toy_scale: toy_scale must be > 0, got -1.0$"):
        config.from_saved({**toy_rule, "sweep": {"toy_scale": [1.0, -1.0]}})
    with pytest.raises(ConfigError, match=r"^toy_scale \* lr must be < 1, got 1000.0 \* "):
        config.from_dict({**toy_rule, "toy_scale": 1000.0})
    with pytest.raises(ConfigError, match=r"^sweep.toy_scale: toy_scale is an option of the update rule 'toy_gd'"):
        config.from_saved({**toy_rule, "algo": "ppo", "sweep": {"toy_scale": [1.0, 2.0]}})
    assert "toy_scale" in overrides_lib.option_help() and "traced (toy_gd rule), sweepable" in overrides_lib.option_help()


def test_rule_declarations_are_checked(toy_rule, monkeypatch):
    """A program's algos share one rule; a rule without Segments refuses recompute_adv; a rule's
    metric and option names must be new; an unregistered rule is a clear error."""
    static = config.from_dict(toy_rule).static
    with pytest.raises(ValueError, match="different update rules"):
        Trainer(dataclasses.replace(static, algo="toy+ppo"))
    with pytest.raises(ConfigError, match="recompute_adv=true .* does not apply"):
        Trainer(dataclasses.replace(static, recompute_adv=True, unroll_length=4))
    monkeypatch.setattr(OneStepGD, "metric_names", ("toy_steps", "grad_norm"))
    with pytest.raises(ValueError, match="grad_norm"):
        Trainer(static)

    @struct.dataclass
    class Clash:
        lr: Any = opt(1.0, "a name the program has")

    with pytest.raises(TypeError, match=r"option names \['lr'\] are taken"):
        registry.register(type("Other", (OneStepGD,), {"name": "other", "static_options": None,
                                                    "traced_options": Clash}))
    monkeypatch.setitem(ALGOS, "toy", Surrogate("ratio_clip", rule="nope"))
    with pytest.raises(ValueError, match="unknown update rule 'nope'"):
        Trainer(static)


def test_surrogate_loss_is_policy_losss_loss():
    """The rule's loss (no info) is policy_loss's, for every row and for a multi-row selection."""
    rng = np.random.default_rng(0)
    logp_old = jnp.asarray(rng.normal(size=64), jnp.float32)
    logp = logp_old + jnp.asarray(0.3 * rng.normal(size=64), jnp.float32)
    adv = jnp.asarray(rng.normal(size=64), jnp.float32)
    dists = ((jnp.zeros((64, 2)), jnp.ones((64, 2))), (jnp.full((64, 2), 0.1), jnp.full((64, 2), 1.2)))
    for algo in ALGOS:
        want, _ = surrogates.policy_loss(algo, logp, logp_old, adv, 0.2, 0.5, *dists)
        got = surrogates.surrogate_loss(algo, logp, logp_old, adv, 0.2, 0.5, *dists)
        assert float(got) == float(want), algo
    ids = ("ppo", "wpo", "btrpo")
    for i, algo in enumerate(ids):
        k = jnp.asarray(i, jnp.int32)
        got = surrogates.surrogate_loss(ids, logp, logp_old, adv, 0.2, 0.5, *dists, index=k)
        want = surrogates.surrogate_loss(algo, logp, logp_old, adv, 0.2, 0.5, *dists)
        np.testing.assert_allclose(float(got), float(want), rtol=1e-6, err_msg=algo)


def test_needs_dists_is_the_rows_declaration(monkeypatch):
    """A row reads the Gaussians exactly when its penalty is one of DIST_PENALTIES; a new such
    penalty is one entry there (read by penalty_value with no special case), and a row without
    one ignores the distribution parameters it is given."""
    assert {a for a, s in ALGOS.items() if s.needs_dists} == {"wpo"}
    assert all(s.continuous_only == s.needs_dists for s in ALGOS.values())
    monkeypatch.setitem(surrogates.DIST_PENALTIES, "mean_sq",
                        lambda m0, s0, m1, s1: jnp.sum(jnp.square(m1 - m0), axis=-1))
    row = Surrogate("ratio", "mean_sq")
    assert row.needs_dists
    x = surrogates.ratios(jnp.zeros(3), jnp.zeros(3))
    old, new = (jnp.zeros((3, 2)), jnp.ones((3, 2))), (jnp.ones((3, 2)), jnp.ones((3, 2)))
    assert float(surrogates.penalty_value(row, x, old, new)) == 2.0
    with pytest.raises(ValueError, match="dist_old"):
        surrogates.penalty_value(row, x)
    assert float(surrogates.penalty_value(ALGOS["btrpo"], x, "ignored", "ignored")) == 0.0


def test_head_noise_is_the_rollout_draw():
    """ActionHead.noise recovers the standard-normal draw of a stored sample (mean + std * noise
    is the sample again) without a gradient; discrete heads have none."""
    head = ActionHead(discrete=False, squash="tanh")
    mean, std, eps = jnp.array([0.5, -1.0]), jnp.array([0.3, 0.8]), jnp.array([1.0, -0.5])
    u = mean + std * eps
    np.testing.assert_allclose(np.asarray(head.noise((mean, std), u)), np.asarray(eps), rtol=1e-6)
    g = jax.grad(lambda m: jnp.sum(head.noise((m, std), u)))(mean)
    assert float(jnp.max(jnp.abs(g))) == 0.0
    assert ActionHead(discrete=True).noise(jnp.zeros(3), jnp.zeros((), jnp.int32)) is None


def test_eval_names_follow_the_rules_metrics(toy_rule):
    """With evaluation on, the chunk reports the rule's metric_names and EVAL_NAMES."""
    cfg = config.from_dict(toy_rule)
    hyper = cfg.hyper.as_arrays()
    tr = Trainer(dataclasses.replace(cfg.static, eval_every=1, eval_episodes=1))
    state = jax.eval_shape(tr.init, jax.random.PRNGKey(0), hyper)
    _, m = jax.eval_shape(lambda st: tr.update_chunk(st, hyper, 1), state)
    assert set(m) == set(tr.metric_names) | set(EVAL_NAMES)
    _, m = jax.eval_shape(lambda st: tr.update(st, hyper), state)
    assert set(m) == set(METRIC_NAMES) | {"toy_steps"}
