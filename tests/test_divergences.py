"""Unit tests of ``overlap_jax.core.divergences`` (SPEC section 3).

Point values are worked out by hand (written with ``math``); the Monte-Carlo checks compare the
sample estimators with the closed forms within 3 standard errors computed from the samples; the
closed forms themselves are checked against NumPy formulas written here.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.core import divergences as dv

L2 = math.log(2.0)
L4 = math.log(4.0)

# (log_r, {estimator: hand value})
HAND_POINTS = [
    # r = 2, q = sqrt 2
    (L2, {
        "kl": 1.0 - L2,                                    # (2-1) - log 2
        "reverse_kl": 2 * L2 - 1.0,                        # 2 log 2 - 1
        "chi2": 1.0,                                       # (2-1)^2
        "jeffreys": L2,                                    # (2-1) log 2
        "js": 0.5 * (2 * L2 - 3 * math.log(1.5)),          # 0.5 [2 log 2 - 3 log(3/2)]
        "bc": 3.0 - 2.0 * math.sqrt(2.0),                  # (1 - sqrt 2)^2
    }),
    # r = 1/4, q = 1/2
    (-L4, {
        "kl": -0.75 + L4,
        "reverse_kl": -0.25 * L4 + 0.75,
        "chi2": 0.5625,
        "jeffreys": 0.75 * L4,
        "js": 0.5 * (-0.25 * L4 - 1.25 * math.log(0.625)),
        "bc": 0.25,
    }),
]


@pytest.mark.parametrize("log_r,expected", HAND_POINTS, ids=["r=2", "r=1/4"])
def test_estimators_at_hand_points(log_r, expected):
    """Each per-sample estimator equals its SPEC formula at r = 2 and r = 1/4."""
    assert set(expected) == set(dv.ESTIMATORS)
    for name, ref in expected.items():
        got = float(dv.ESTIMATORS[name](jnp.float32(log_r)))
        np.testing.assert_allclose(got, ref, rtol=1e-5, err_msg=name)
        got = float(getattr(dv, name)(jnp.float32(log_r)))
        np.testing.assert_allclose(got, ref, rtol=1e-5, err_msg=name)


def test_jeffreys_is_kl_plus_reverse_kl_per_sample():
    """(r-1) log r = [(r-1) - log r] + [r log r - (r-1)] for every sample."""
    x = jnp.linspace(-4.0, 4.0, 41)
    np.testing.assert_allclose(np.asarray(dv.jeffreys(x)),
                               np.asarray(dv.kl(x) + dv.reverse_kl(x)), rtol=1e-5, atol=1e-6)


def test_js_limits_are_finite_and_bounded():
    """JS per-sample value tends to 0.5 log 2 as r -> 0 (f(0) = -0.5 log(1/2)) and stays finite for
    large log r (the logaddexp form); it is never above its r -> 0 / r -> inf envelope."""
    np.testing.assert_allclose(float(dv.js(jnp.float32(-30.0))), 0.5 * L2, rtol=1e-5)
    big = np.asarray(dv.js(jnp.asarray([20.0, 40.0, 80.0], jnp.float32)))
    assert np.all(np.isfinite(big)) and np.all(big > 0)
    # f(r) -> 0.5 r log 2 for r -> inf: check the ratio at log r = 20
    np.testing.assert_allclose(big[0] / (0.5 * math.exp(20.0) * L2), 1.0, rtol=1e-3)


@pytest.mark.parametrize("x", [1e-3, -1e-3])
def test_small_log_r_has_no_cancellation(x):
    """Near r = 1 the estimators follow their second-order expansions c * x^2 (kl, reverse KL:
    1/2; chi2, jeffreys: 1; bc: 1/4) at x = +-1e-3 (expm1-based, no 1 - 1 loss in float32)."""
    second = {"kl": 0.5, "reverse_kl": 0.5, "chi2": 1.0, "jeffreys": 1.0, "bc": 0.25}
    for name, c in second.items():
        got = float(dv.ESTIMATORS[name](jnp.float32(x)))
        np.testing.assert_allclose(got, c * x * x, rtol=3e-3, err_msg=name)


def test_js_small_log_r_nonnegative_and_accurate():
    """The JS per-sample value is >= 0 for every |log r| in [1e-6, 1e-3] and within 3% of its
    expansion x^2 / 8 at x = +-1e-3 (as the other estimators are), and continuous across the
    switch between the series and the closed form at |log r| = 2e-2."""
    x = np.concatenate([np.logspace(-6, -3, 13), -np.logspace(-6, -3, 13)])
    v = np.asarray(dv.js(jnp.asarray(x, jnp.float32)))
    assert np.all(v >= 0), x[v < 0]
    for x0 in (1e-3, -1e-3):
        np.testing.assert_allclose(float(dv.js(jnp.float32(x0))), x0 * x0 / 8, rtol=3e-2)
    for edge in (2e-2, -2e-2):
        lo, hi = float(dv.js(jnp.float32(edge * 0.999))), float(dv.js(jnp.float32(edge * 1.001)))
        r = np.exp(edge)
        exact = 0.5 * (r * edge - (1 + r) * np.log((1 + r) / 2))
        np.testing.assert_allclose([lo, hi], [exact * 0.999**2, exact * 1.001**2], rtol=5e-3)


def test_estimate_mean_weights_and_errors():
    """estimate = mean of the per-sample estimator; with weights a weighted mean (a 0/1 mask
    drops samples); an unknown name is a ValueError listing the allowed names."""
    x = np.array([0.3, -0.7, 1.2, 0.0], np.float32)
    xd = x.astype(np.float64)
    np.testing.assert_allclose(float(dv.estimate("kl", jnp.asarray(x))),
                               np.mean(np.exp(xd) - 1 - xd), rtol=1e-5)
    mask = jnp.asarray([1.0, 1.0, 0.0, 1.0])
    ref = np.mean((np.exp(xd) - 1) ** 2 * np.array([1, 1, 0, 1])) * 4 / 3
    np.testing.assert_allclose(float(dv.estimate("chi2", jnp.asarray(x), mask)), ref, rtol=1e-5)
    with pytest.raises(ValueError, match="allowed") as e:
        dv.estimate("tv", jnp.asarray(x))
    for name in dv.ESTIMATORS:
        assert name in str(e.value)


def test_bhattacharyya_coefficient_is_mean_sqrt_ratio():
    """BC estimate = E_old[sqrt(r)]."""
    x = np.array([0.4, -1.0, 0.1], np.float64)
    np.testing.assert_allclose(float(dv.bhattacharyya_coefficient(jnp.asarray(x, jnp.float32))),
                               np.mean(np.exp(x / 2)), rtol=1e-6)


# ---- Gaussian closed forms ---------------------------------------------------------------------

MU0 = np.array([0.0, 0.5, -0.3])
S0 = np.array([1.0, 0.8, 1.2])
MU1 = np.array([0.3, 0.4, -0.1])
S1 = np.array([1.1, 0.7, 1.0])


def np_gauss_kl(m0, s0, m1, s1):
    """KL(N0 || N1) = sum log(s1/s0) + (s0^2 + (m0-m1)^2) / (2 s1^2) - 1/2."""
    return np.sum(np.log(s1 / s0) + (s0**2 + (m0 - m1) ** 2) / (2 * s1**2) - 0.5, axis=-1)


def np_gauss_bc(m0, s0, m1, s1):
    """prod sqrt(2 s0 s1 / (s0^2 + s1^2)) exp(-(m0-m1)^2 / (4 (s0^2 + s1^2)))."""
    v = s0**2 + s1**2
    return np.prod(np.sqrt(2 * s0 * s1 / v) * np.exp(-((m0 - m1) ** 2) / (4 * v)), axis=-1)


def np_gauss_chi2(m0, s0, m1, s1):
    """chi2(new || old) = E_old[r^2] - 1, with, per dimension,
    int N1^2 / N0 = s0^2 / (s1 sqrt(2 s0^2 - s1^2)) exp((m1-m0)^2 / (2 s0^2 - s1^2))."""
    d = 2 * s0**2 - s1**2
    return np.prod(s0**2 / (s1 * np.sqrt(d)) * np.exp((m1 - m0) ** 2 / d), axis=-1) - 1.0


def _f32(*a):
    return tuple(jnp.asarray(v, jnp.float32) for v in a)


def test_gaussian_kl_and_bc_hand_example():
    """1-D: KL(N(0,1) || N(1,2)) = log 2 + 2/8 - 1/2 = 0.443147;
    BC(N(0,1), N(1,2)) = sqrt(4/5) exp(-1/20) = 0.850806; KL of equal Gaussians 0, BC 1."""
    args = _f32([0.0], [1.0], [1.0], [2.0])
    np.testing.assert_allclose(float(dv.gaussian_kl(*args)), L2 + 0.25 - 0.5, rtol=1e-5)
    np.testing.assert_allclose(float(dv.gaussian_bc(*args)),
                               math.sqrt(0.8) * math.exp(-0.05), rtol=1e-5)
    same = _f32(MU0, S0, MU0, S0)
    assert float(dv.gaussian_kl(*same)) == pytest.approx(0.0, abs=1e-6)
    assert float(dv.gaussian_bc(*same)) == pytest.approx(1.0, abs=1e-6)


def test_gaussian_closed_forms_match_numpy_batched():
    """gaussian_kl / gaussian_bc reduce over the last axis only ([B, d] -> [B]) and match the
    NumPy formulas; BC is symmetric, KL is not."""
    rng = np.random.default_rng(0)
    m0, m1 = rng.normal(size=(2, 4, 3))
    s0, s1 = np.exp(rng.normal(scale=0.3, size=(2, 4, 3)))
    kl = np.asarray(dv.gaussian_kl(*_f32(m0, s0, m1, s1)))
    bc = np.asarray(dv.gaussian_bc(*_f32(m0, s0, m1, s1)))
    assert kl.shape == (4,) and bc.shape == (4,)
    np.testing.assert_allclose(kl, np_gauss_kl(m0, s0, m1, s1), rtol=1e-5)
    np.testing.assert_allclose(bc, np_gauss_bc(m0, s0, m1, s1), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(dv.gaussian_bc(*_f32(m1, s1, m0, s0))), bc, rtol=1e-5)
    assert not np.allclose(np.asarray(dv.gaussian_kl(*_f32(m1, s1, m0, s0))), kl, rtol=1e-3)


def test_gaussian_w2_sq_hand_example():
    """W2^2 of diagonal Gaussians = |dmu|^2 + |dsigma|^2: N([0,1],[1,2]) vs N([1,1],[2,2]) -> 2;
    batched over leading axes, symmetric."""
    np.testing.assert_allclose(float(dv.gaussian_w2_sq(*_f32([0, 1], [1, 2], [1, 1], [2, 2]))),
                               2.0, rtol=1e-6)
    got = np.asarray(dv.gaussian_w2_sq(*_f32([[0, 0], [1, -1]], [[1, 1], [0.5, 2]],
                                              [[3, 4], [1, -1]], [[1, 1], [1.5, 1]])))
    np.testing.assert_allclose(got, [25.0, 2.0], rtol=1e-6)  # 9+16 ; 1+1
    np.testing.assert_allclose(
        float(dv.gaussian_w2_sq(*_f32([1, 1], [2, 2], [0, 1], [1, 2]))), 2.0, rtol=1e-6)


@pytest.fixture(scope="module")
def gaussian_samples():
    """200k draws a ~ N(MU0, S0) (3-D diagonal) and log r = log N1(a) - log N0(a), in float32."""
    n = 200_000
    z = jax.random.normal(jax.random.PRNGKey(0), (n, 3), jnp.float32)
    mu0, s0, mu1, s1 = _f32(MU0, S0, MU1, S1)
    a = mu0 + s0 * z

    def logpdf(mu, s):
        return jnp.sum(-0.5 * jnp.square((a - mu) / s) - jnp.log(s), axis=-1)  # 2pi cancels

    return logpdf(mu1, s1) - logpdf(mu0, s0)


def _assert_within_3se(samples, target, what):
    s = np.asarray(samples, np.float64)
    se = s.std(ddof=1) / math.sqrt(s.size)
    assert abs(s.mean() - target) < 3 * se + 1e-6, (what, s.mean(), target, se)


def test_monte_carlo_matches_gaussian_closed_forms(gaussian_samples):
    """Under a ~ pi_old: mean k3 ~= KL(old||new), mean q ~= BC, mean (1-q)^2 ~= 2(1 - BC),
    mean reverse_kl ~= KL(new||old), mean jeffreys ~= the sum, mean chi2 ~= chi2(new||old),
    each within 3 standard errors; and the library's estimate() agrees with the sample mean."""
    x = gaussian_samples
    kl_on = float(dv.gaussian_kl(*_f32(MU0, S0, MU1, S1)))
    kl_no = float(dv.gaussian_kl(*_f32(MU1, S1, MU0, S0)))
    bc = float(dv.gaussian_bc(*_f32(MU0, S0, MU1, S1)))
    # closed forms vs NumPy formulas, and the test is not vacuous (divergences are not tiny)
    np.testing.assert_allclose(kl_on, np_gauss_kl(MU0, S0, MU1, S1), rtol=1e-5)
    np.testing.assert_allclose(kl_no, np_gauss_kl(MU1, S1, MU0, S0), rtol=1e-5)
    np.testing.assert_allclose(bc, np_gauss_bc(MU0, S0, MU1, S1), rtol=1e-5)
    assert kl_on > 0.05 and kl_no > 0.05 and bc < 0.99
    _assert_within_3se(dv.kl(x), kl_on, "kl")
    _assert_within_3se(jnp.exp(0.5 * x), bc, "bc coefficient")
    _assert_within_3se(dv.bc(x), 2 * (1 - bc), "bc penalty")
    _assert_within_3se(dv.reverse_kl(x), kl_no, "reverse_kl")
    _assert_within_3se(dv.jeffreys(x), kl_on + kl_no, "jeffreys")
    _assert_within_3se(dv.chi2(x), np_gauss_chi2(MU0, S0, MU1, S1), "chi2")
    np.testing.assert_allclose(float(dv.estimate("kl", x)), np.mean(np.asarray(dv.kl(x), np.float64)),
                               rtol=1e-4)
    np.testing.assert_allclose(float(dv.bhattacharyya_coefficient(x)),
                               np.mean(np.exp(0.5 * np.asarray(x, np.float64))), rtol=1e-4)


def test_monte_carlo_js_matches_quadrature():
    """1-D Gaussians: mean of the JS estimator under pi_old ~= JS(old, new) computed by
    quadrature, 0.5 KL(P||M) + 0.5 KL(Q||M) with M = (P+Q)/2."""
    m0, s0, m1, s1 = 0.0, 1.0, 0.8, 1.3
    g = np.linspace(-15, 15, 200_001)
    p = np.exp(-0.5 * ((g - m0) / s0) ** 2) / (math.sqrt(2 * math.pi) * s0)
    q = np.exp(-0.5 * ((g - m1) / s1) ** 2) / (math.sqrt(2 * math.pi) * s1)
    m = 0.5 * (p + q)
    js_ref = np.trapezoid(0.5 * p * np.log(p / m) + 0.5 * q * np.log(q / m), g)
    z = jax.random.normal(jax.random.PRNGKey(1), (200_000,), jnp.float32)
    a = m0 + s0 * z
    x = (-0.5 * ((a - m1) / s1) ** 2 - math.log(s1)) - (-0.5 * ((a - m0) / s0) ** 2 - math.log(s0))
    assert js_ref > 0.02
    _assert_within_3se(dv.js(x), js_ref, "js")


# ---- categorical closed forms ------------------------------------------------------------------


def _softmax(z):
    e = np.exp(z - z.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


def test_categorical_closed_forms_vs_exact_sums():
    """categorical_kl = sum p log(p/q), categorical_bc = sum sqrt(p q) over the last axis
    (batched [2, 3] -> [2]); both invariant to a per-row logit shift; KL 0 and BC 1 at equality."""
    lo = np.array([[0.2, -1.0, 0.5], [2.0, 0.0, -3.0]])
    ln = np.array([[0.0, 0.3, -0.2], [0.0, 1.0, 0.5]])
    p, q = _softmax(lo), _softmax(ln)
    kl_ref = np.sum(p * np.log(p / q), -1)
    bc_ref = np.sum(np.sqrt(p * q), -1)
    kl = np.asarray(dv.categorical_kl(*_f32(lo, ln)))
    bc = np.asarray(dv.categorical_bc(*_f32(lo, ln)))
    assert kl.shape == (2,) and bc.shape == (2,)
    np.testing.assert_allclose(kl, kl_ref, rtol=1e-5)
    np.testing.assert_allclose(bc, bc_ref, rtol=1e-5)
    shift = np.array([[5.0], [-2.0]])
    np.testing.assert_allclose(np.asarray(dv.categorical_kl(*_f32(lo + shift, ln - shift))),
                               kl_ref, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(dv.categorical_bc(*_f32(lo + shift, ln))), bc_ref,
                               rtol=1e-5)
    np.testing.assert_allclose(np.asarray(dv.categorical_kl(*_f32(lo, lo))), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(dv.categorical_bc(*_f32(lo, lo))), 1.0, rtol=1e-6)


def test_categorical_hand_example():
    """Uniform over 2 vs (3/4, 1/4): KL = 0.5 log(2/3) + 0.5 log 2 = 0.5 log(4/3) = 0.143841;
    BC = sqrt(3/8) + sqrt(1/8) = 0.965926."""
    lo = [0.0, 0.0]
    ln = [math.log(3.0), 0.0]
    np.testing.assert_allclose(float(dv.categorical_kl(*_f32(lo, ln))), 0.5 * math.log(4 / 3),
                               rtol=1e-5)
    np.testing.assert_allclose(float(dv.categorical_bc(*_f32(lo, ln))),
                               math.sqrt(3 / 8) + math.sqrt(1 / 8), rtol=1e-6)


def test_categorical_sample_estimates_match_closed_forms():
    """Exact expectation over a ~ Cat_old (a weighted sum over the 3 actions, not sampling) of the
    k3 estimator equals categorical_kl and of q equals categorical_bc."""
    lo = np.array([0.2, -1.0, 0.5])
    ln = np.array([0.0, 0.3, -0.2])
    p, q = _softmax(lo), _softmax(ln)
    x = jnp.asarray(np.log(q / p), jnp.float32)
    w = jnp.asarray(p, jnp.float32)
    np.testing.assert_allclose(float(jnp.sum(w * dv.kl(x))),
                               float(dv.categorical_kl(*_f32(lo, ln))), rtol=1e-5)
    np.testing.assert_allclose(float(jnp.sum(w * jnp.exp(0.5 * x))),
                               float(dv.categorical_bc(*_f32(lo, ln))), rtol=1e-6)
    np.testing.assert_allclose(float(dv.estimate("bc", x, w)),
                               2 * (1 - float(dv.categorical_bc(*_f32(lo, ln)))), rtol=1e-4)
