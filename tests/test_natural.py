"""The natural step's pieces (overlap_jax/core/rules/natural.py) and the trust regions' quadratic
models (overlap_jax/core/constraints.py) against explicit linear algebra."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from overlap_jax.core import divergences
from overlap_jax.core.constraints import HELLINGER, KL
from overlap_jax.core.rules import natural


def spd(n: int, seed: int = 0) -> np.ndarray:
    a = np.random.default_rng(seed).normal(size=(n, n))
    return a @ a.T + 0.5 * np.eye(n)


def test_conjugate_gradient_solves_a_random_spd_system():
    a, b = spd(12), np.random.default_rng(1).normal(size=12)
    res = natural.conjugate_gradient(lambda v: jnp.asarray(a, jnp.float32) @ v, jnp.asarray(b, jnp.float32), 40)
    np.testing.assert_allclose(np.asarray(res.x), np.linalg.solve(a, b), rtol=2e-3, atol=2e-4)
    assert float(res.residual) < 1e-3


def test_conjugate_gradient_stops_early_and_vmaps():
    """n iterations solve an n x n system exactly (up to rounding); further iterations leave
    the iterate unchanged; vmapped rows equal rows solved alone."""
    a = jnp.asarray(spd(4), jnp.float32)
    bs = jnp.asarray(np.random.default_rng(2).normal(size=(3, 4)), jnp.float32)
    solve = lambda b, n: natural.conjugate_gradient(lambda v: a @ v, b, n)  # noqa: E731
    x4, x50 = solve(bs[0], 4).x, solve(bs[0], 50).x
    np.testing.assert_allclose(np.asarray(x4), np.asarray(x50), rtol=1e-4, atol=1e-5)
    batched = jax.vmap(lambda b: solve(b, 10).x)(bs)
    for i in range(3):
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(solve(bs[i], 10).x), rtol=1e-5, atol=1e-6)


def tiny_policy(discrete: bool):
    """A 2-layer tanh policy on 5 observations: a flat parameter vector and its dist params."""
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(0), 3)
    params = {"w1": 0.5 * jax.random.normal(k1, (3, 6)), "w2": 0.5 * jax.random.normal(k2, (6, 2)),
              "log_std": jnp.full((2,), -0.3)}
    flat, unravel = ravel_pytree(params)
    obs = jax.random.normal(k3, (5, 3))

    def dist(x):
        p = unravel(x)
        out = jnp.tanh(obs @ p["w1"]) @ p["w2"]
        return out if discrete else (out, jnp.exp(p["log_std"]) * jnp.ones_like(out))

    def kl_to(x_old):
        old = jax.lax.stop_gradient(dist(x_old))
        if discrete:
            return lambda x: jnp.mean(divergences.categorical_kl(old, dist(x)))
        return lambda x: jnp.mean(divergences.gaussian_kl(*old, *dist(x)))
    return flat, kl_to


@pytest.mark.parametrize("discrete", [True, False])
def test_fisher_vector_product_equals_the_explicit_fisher(discrete):
    """F v by forward-over-reverse equals (explicit Hessian of the mean KL at old) v + damping v;
    the KL is stationary at old and its Hessian there symmetric positive semi-definite (a Fisher)."""
    x, kl_to = tiny_policy(discrete)
    kl = kl_to(x)
    v = jax.random.normal(jax.random.PRNGKey(3), x.shape)
    hess = jax.hessian(kl)(x)
    fv = natural.fisher_vector_product(kl, x, v, jnp.float32(0.1))
    np.testing.assert_allclose(np.asarray(fv), np.asarray(hess @ v + 0.1 * v), rtol=1e-4, atol=1e-6)
    assert float(jnp.max(jnp.abs(jax.grad(kl)(x)))) < 1e-6  # the KL is stationary at old
    eig = np.linalg.eigvalsh(np.asarray(hess, np.float64))
    assert eig.min() > -1e-5 and np.allclose(hess, hess.T, atol=1e-6)


@pytest.mark.parametrize("constraint", [KL, HELLINGER], ids=str)
def test_step_scale_puts_the_quadratic_model_on_the_bound(constraint):
    a = jnp.asarray(spd(6, 4), jnp.float32)
    d = jnp.arange(1.0, 7.0)
    s = natural.step_scale(d, a @ d, jnp.float32(0.01), constraint.quadratic)
    model = constraint.quadratic * (s * d) @ a @ (s * d)
    assert float(model) == pytest.approx(0.01, rel=1e-5)


def test_hellinger_quadratic_model_matches_the_gaussian_closed_form():
    """H^2 = 1 - BC ~ delta^T F delta / 8 for a small step of a Gaussian's mean (F = 1/sigma^2)."""
    sigma, dmu = 0.7, 1e-2
    bc = divergences.gaussian_bc(jnp.zeros(1), jnp.full(1, sigma), jnp.full(1, dmu), jnp.full(1, sigma))
    h2 = 1.0 - float(bc)
    assert h2 == pytest.approx(HELLINGER.quadratic * dmu**2 / sigma**2, rel=1e-3)
    kl = float(divergences.gaussian_kl(jnp.zeros(1), jnp.full(1, sigma), jnp.full(1, dmu), jnp.full(1, sigma)))
    assert kl == pytest.approx(KL.quadratic * dmu**2 / sigma**2, rel=1e-3)


def test_line_search_accepts_the_first_improving_step_within_the_bound():
    """Surrogate -(x - 1)^2 from 0 with a full step of 4: steps 4 and 2 do not improve (the
    first) or break the bound |x| <= 1.5 (the second: x=2), 1 is accepted after 2 halvings."""
    f = lambda x: -jnp.sum((x - 1.0) ** 2)  # noqa: E731
    c = lambda x: jnp.max(jnp.abs(x))  # noqa: E731
    res = natural.line_search(f, c, jnp.zeros(1), jnp.full(1, 4.0), jnp.float32(1.5), 10)
    assert bool(res.accepted) and int(res.backtracks) == 2
    np.testing.assert_allclose(np.asarray(res.x), [1.0])
    assert float(res.improvement) == pytest.approx(1.0) and float(res.constraint) == pytest.approx(1.0)


def test_line_search_keeps_the_old_parameters_when_nothing_is_accepted():
    f = lambda x: -jnp.sum(x**2)  # noqa: E731  (every step from 0 makes it worse)
    res = natural.line_search(f, lambda x: jnp.zeros(()), jnp.zeros(2), jnp.ones(2), jnp.float32(1.0), 5)
    assert not bool(res.accepted) and int(res.backtracks) == 5
    np.testing.assert_array_equal(np.asarray(res.x), [0.0, 0.0])
    assert float(res.improvement) == 0.0


def test_line_search_vmaps_per_row():
    """Rows finish after different numbers of halvings; each equals its search alone."""
    f = lambda x: -jnp.sum((x - 1.0) ** 2)  # noqa: E731
    c = lambda x: jnp.max(jnp.abs(x))  # noqa: E731
    steps = jnp.asarray([[4.0], [1.0], [-3.0]])
    out = jax.vmap(lambda s: natural.line_search(f, c, jnp.zeros(1), s, jnp.float32(1.5), 6))(steps)
    for i in range(3):
        one = natural.line_search(f, c, jnp.zeros(1), steps[i], jnp.float32(1.5), 6)
        assert bool(out.accepted[i]) == bool(one.accepted) and int(out.backtracks[i]) == int(one.backtracks)
        np.testing.assert_array_equal(np.asarray(out.x[i]), np.asarray(one.x))
    assert [bool(a) for a in out.accepted] == [True, True, False]
