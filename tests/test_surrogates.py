"""Unit tests of ``overlap_jax.core.surrogates`` (SPEC sections 2, 3 and 5).

Every reference number below comes from an independent NumPy (float64) re-implementation of the
SPEC formulas written in this file, including the analytic derivatives w.r.t. log pi_theta, or is
a literal worked out by hand. The library is only called to produce the value under test.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.core import divergences, surrogates
from overlap_jax.core.surrogates import ALGOS, policy_loss, ratio_diagnostics

EPS = 0.2
BETA = 0.5

# ---- independent NumPy reference (SPEC section 2 and 3) -------------------------------------
# Each base: (value(logp, r, q, A, eps), d value / d logp).  Each penalty: (f(log_r), f'(log_r)).


def _ppo(logp, r, q, a, eps):
    unclipped, clipped = r * a, np.clip(r, 1 - eps, 1 + eps) * a
    val = np.minimum(unclipped, clipped)
    # gradient flows only when the unclipped branch is the one the min picks
    grad = np.where(unclipped <= clipped, r * a, 0.0)
    return val, grad


def _bppo(logp, r, q, a, eps):
    unclipped, clipped = q * a, np.clip(q, 1 - eps, 1 + eps) * a
    val = 2 * np.minimum(unclipped, clipped)
    grad = np.where(unclipped <= clipped, q * a, 0.0)  # d(2qA)/dlogp = qA
    return val, grad


REF_BASE = {
    "vpg": lambda logp, r, q, a, eps: (logp * a, a),
    "ratio": lambda logp, r, q, a, eps: (r * a, r * a),
    "ppo": _ppo,
    "sqrt": lambda logp, r, q, a, eps: (2 * q * a, q * a),
    "bppo": _bppo,
}


def _js_val(x):
    r = np.exp(x)
    return 0.5 * (r * x - (1 + r) * np.log((1 + r) / 2))


REF_PEN = {
    "kl": (lambda x: np.exp(x) - 1 - x, lambda x: np.exp(x) - 1),
    "reverse_kl": (lambda x: np.exp(x) * x - (np.exp(x) - 1), lambda x: np.exp(x) * x),
    "chi2": (lambda x: (np.exp(x) - 1) ** 2, lambda x: 2 * (np.exp(x) - 1) * np.exp(x)),
    "jeffreys": (lambda x: (np.exp(x) - 1) * x, lambda x: np.exp(x) * x + np.exp(x) - 1),
    "js": (_js_val, lambda x: 0.5 * np.exp(x) * np.log(2 * np.exp(x) / (1 + np.exp(x)))),
    "bc": (
        lambda x: (1 - np.exp(x / 2)) ** 2,
        lambda x: np.exp(x / 2) * (np.exp(x / 2) - 1),
    ),
}

DIVS = ("kl", "reverse_kl", "js", "chi2", "jeffreys", "bc")
# algo id -> (reference base, reference penalty or None), written from the SPEC table by hand
REF_ALGOS = {
    "vpg": ("vpg", None),
    "ppo": ("ppo", None),
    "bppo": ("bppo", None),
    "btrpo": ("sqrt", "bc"),
    "trpo_kl": ("ratio", "kl"),
    **{f"ppo_{d}": ("ppo", d) for d in DIVS},
    "bppo_kl": ("bppo", "kl"),
    "bppo_bc": ("bppo", "bc"),
}
NON_WPO = sorted(REF_ALGOS)


def ref_loss_and_grad(algo, logp, logp_old, adv, eps, beta):
    """NumPy float64 loss = -(mean base - beta mean penalty) and d loss / d logp."""
    logp, logp_old, adv = (np.asarray(v, np.float64) for v in (logp, logp_old, adv))
    base, pen = REF_ALGOS[algo]
    x = logp - logp_old
    r, q, n = np.exp(x), np.exp(x / 2), logp.size
    bval, bgrad = REF_BASE[base](logp, r, q, adv, eps)
    pval, pgrad = (np.zeros_like(x), np.zeros_like(x)) if pen is None else (
        REF_PEN[pen][0](x), REF_PEN[pen][1](x))
    loss = -(bval.mean() - beta * pval.mean())
    grad = -(bgrad - beta * pgrad) / n
    return loss, grad, pval.mean()


# A hand batch that exercises every branch at eps = 0.2:
#   idx  delta   r      q      A     PPO clip active?        BPPO clip active?
#   0    0.3    1.350  1.162  +1.0  yes (r > 1.2)            no
#   1   -0.4    0.670  0.819  -0.5  yes (r < 0.8)            no
#   2    0.05   1.051  1.025  +2.0  no                       no
#   3    0.5    1.649  1.284  +0.7  yes                      yes (q > 1.2)
#   4   -0.6    0.549  0.741  -1.5  yes                      yes (q < 0.8)
#   5   -0.5    0.607  0.779  +0.8  no (A > 0, other side)   no (A > 0, other side)
LOGP_OLD = np.array([-1.0, -0.5, -2.0, -1.2, -0.7, -1.6], np.float32)
DELTA = np.array([0.3, -0.4, 0.05, 0.5, -0.6, -0.5], np.float32)
LOGP = (LOGP_OLD + DELTA).astype(np.float32)
ADV = np.array([1.0, -0.5, 2.0, 0.7, -1.5, 0.8], np.float32)
PPO_CLIPPED = np.array([1, 1, 0, 1, 1, 0], bool)
BPPO_CLIPPED = np.array([0, 0, 0, 1, 1, 0], bool)


def _loss(algo, logp, logp_old=LOGP_OLD, adv=ADV, eps=EPS, beta=BETA, **kw):
    return policy_loss(algo, jnp.asarray(logp), jnp.asarray(logp_old), jnp.asarray(adv), eps, beta,
                       **kw)


def _grad(algo, logp, logp_old=LOGP_OLD, adv=ADV, eps=EPS, beta=BETA, **kw):
    return np.asarray(jax.grad(lambda lp: _loss(algo, lp, logp_old, adv, eps, beta, **kw)[0])(
        jnp.asarray(logp)))


# ---- the table itself -------------------------------------------------------------------------


def test_algo_table_matches_spec():
    """ALGOS holds exactly the SPEC section 2 ids (SPEC's trpo is the first-order trpo_kl
    here), wpo and the rows beyond the paper (the natural rule, adaptive beta), each with the
    base/penalty pairing of the SPEC table."""
    beyond = {"trpo", "btrpo_natural", "btrpo_adaptive", "ppo_kl_adaptive"}
    assert set(ALGOS) - beyond == set(REF_ALGOS) | {"wpo"}
    base_names = {"vpg": "logp", "ratio": "ratio", "ppo": "ratio_clip", "sqrt": "sqrt",
                  "bppo": "sqrt_clip"}
    for algo, (base, pen) in REF_ALGOS.items():
        assert ALGOS[algo].base == base_names[base], algo
        assert ALGOS[algo].penalty == pen, algo
    assert ALGOS["wpo"].base == "ratio_clip" and ALGOS["wpo"].penalty == "w2"


def test_hand_batch_is_away_from_clip_boundaries():
    """Guard on the fixture: no ratio sits within 1e-3 of a clip edge (gradients well defined)."""
    r, q = np.exp(DELTA.astype(np.float64)), np.exp(DELTA.astype(np.float64) / 2)
    for v in (r, q):
        assert np.all(np.abs(v - (1 + EPS)) > 1e-3) and np.all(np.abs(v - (1 - EPS)) > 1e-3)


# ---- loss value and gradient of every surrogate ------------------------------------------------


def test_literal_ppo_and_bppo_values():
    """Hand-computed literals on two samples: PPO and BPPO loss values and per-sample grads.

    logp_old = 0, delta = (0.3, 0.1), A = (1, -2), eps = 0.2.
    PPO: sample 0 clipped at 1.2*1 = 1.2; sample 1: r = e^0.1 = 1.105171, r*A = -2.210342.
         loss = -(1.2 - 2.210342)/2 = 0.505171; grad = -(0, rA)/2 = (0, 1.105171).
    BPPO: q = (e^0.15, e^0.05) = (1.161834, 1.051271), neither clipped.
         loss = -(2*1.161834 - 4*1.051271)/2 = 0.940708; grad = -qA/2 = (-0.580917, 1.051271).
    """
    logp_old = np.zeros(2, np.float32)
    logp = np.array([0.3, 0.1], np.float32)
    adv = np.array([1.0, -2.0], np.float32)
    loss, _ = _loss("ppo", logp, logp_old, adv, beta=0.0)
    np.testing.assert_allclose(float(loss), 0.505171, rtol=1e-5)
    np.testing.assert_allclose(_grad("ppo", logp, logp_old, adv, beta=0.0), [0.0, 1.105171],
                               rtol=1e-5, atol=1e-7)
    loss, _ = _loss("bppo", logp, logp_old, adv, beta=0.0)
    np.testing.assert_allclose(float(loss), 0.940708, rtol=1e-5)
    np.testing.assert_allclose(_grad("bppo", logp, logp_old, adv, beta=0.0),
                               [-0.580917, 1.051271], rtol=1e-5)


@pytest.mark.parametrize("algo", NON_WPO)
def test_loss_value_and_grad_match_numpy_reference(algo):
    """loss = -(mean base - beta mean penalty) and d loss/d logp match the NumPy reference for
    every non-wpo surrogate on the hand batch (all clip branches, beta = 0.5)."""
    ref_loss, ref_grad, ref_pen = ref_loss_and_grad(algo, LOGP, LOGP_OLD, ADV, EPS, BETA)
    loss, info = _loss(algo, LOGP)
    np.testing.assert_allclose(float(loss), ref_loss, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(float(info["penalty"]), ref_pen, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(float(info["objective"]), -ref_loss + BETA * ref_pen,
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(_grad(algo, LOGP), ref_grad, rtol=1e-5, atol=1e-7)


def test_info_cheap_diagnostics():
    """approx_kl is the mean k3 estimator and ratio_mean the mean ratio."""
    x = DELTA.astype(np.float64)
    _, info = _loss("ppo", LOGP)
    np.testing.assert_allclose(float(info["approx_kl"]), np.mean(np.exp(x) - 1 - x), rtol=1e-5)
    np.testing.assert_allclose(float(info["ratio_mean"]), np.mean(np.exp(x)), rtol=1e-5)


def test_unpenalised_algos_ignore_beta():
    """vpg, ppo, bppo report penalty 0 and their loss does not depend on beta."""
    for algo in ("vpg", "ppo", "bppo"):
        l0, i0 = _loss(algo, LOGP, beta=0.0)
        l1, _ = _loss(algo, LOGP, beta=7.0)
        assert float(i0["penalty"]) == 0.0
        # the same eager ops on the same inputs but beta: exact unless beta is used
        np.testing.assert_allclose(float(l0), float(l1), rtol=0, atol=0)


# ---- wpo: Gaussian policy, gradient w.r.t. the new mean -----------------------------------------

_MU0 = np.array([[0.0, 0.5], [0.2, -0.3], [-0.4, 0.1], [0.3, 0.3]], np.float32)
_S0 = np.array([[1.0, 0.8], [0.6, 1.2], [0.9, 0.9], [1.1, 0.7]], np.float32)
_Z = np.array([[0.5, -1.0], [1.2, 0.3], [-0.7, 0.8], [0.1, -0.2]], np.float32)
_ACT = (_MU0 + _S0 * _Z).astype(np.float32)
_MU1 = np.array([[0.25, 0.3], [0.1, -0.1], [-0.2, 0.3], [0.3, 0.5]], np.float32)
_S1 = np.array([[0.9, 0.8], [0.7, 1.1], [0.9, 1.0], [1.0, 0.8]], np.float32)
_ADV_W = np.array([1.0, -0.8, 0.5, -1.2], np.float32)


def _np_logpdf(a, mu, s):
    return np.sum(-0.5 * ((a - mu) / s) ** 2 - np.log(s) - 0.5 * np.log(2 * np.pi), axis=-1)


def _jnp_logpdf(a, mu, s):
    return jnp.sum(-0.5 * jnp.square((a - mu) / s) - jnp.log(s) - 0.5 * jnp.log(2 * jnp.pi),
                   axis=-1)


def _wpo_loss(mu1, s1=_S1, mu0=_MU0, s0=_S0, beta=BETA):
    logp_old = _jnp_logpdf(_ACT, mu0, s0)
    logp = _jnp_logpdf(_ACT, mu1, s1)
    return policy_loss("wpo", logp, logp_old, jnp.asarray(_ADV_W), EPS, beta,
                       dist_old=(jnp.asarray(mu0), jnp.asarray(s0)),
                       dist_new=(mu1, jnp.asarray(s1)))


def test_wpo_loss_and_grad_wrt_mean_new():
    """wpo = PPO - beta * mean ||dmu||^2 + ||dsigma||^2: value and d loss / d mean_new equal the
    analytic -(1/n)[g_i (a - mu1)/s1^2 - 2 beta (mu1 - mu0)], g_i the PPO per-sample grad."""
    a, mu0, s0, mu1, s1, adv = (v.astype(np.float64) for v in (_ACT, _MU0, _S0, _MU1, _S1, _ADV_W))
    x = _np_logpdf(a, mu1, s1) - _np_logpdf(a, mu0, s0)
    r = np.exp(x)
    # fixture guard: mixture of clipped and unclipped samples, away from the clip edges
    assert np.all(np.abs(r - 1.2) > 1e-3) and np.all(np.abs(r - 0.8) > 1e-3)
    bval, g = _ppo(None, r, None, adv, EPS)
    assert 0 < np.count_nonzero(g) < len(g)
    w2 = np.sum((mu0 - mu1) ** 2 + (s0 - s1) ** 2, axis=-1)
    n = len(adv)
    ref_loss = -(bval.mean() - BETA * w2.mean())
    ref_grad = -(g[:, None] * (a - mu1) / s1**2 - 2 * BETA * (mu1 - mu0)) / n

    loss, info = _wpo_loss(jnp.asarray(_MU1))
    np.testing.assert_allclose(float(loss), ref_loss, rtol=1e-5)
    np.testing.assert_allclose(float(info["penalty"]), w2.mean(), rtol=1e-5)
    grad = jax.grad(lambda m: _wpo_loss(m)[0])(jnp.asarray(_MU1))
    np.testing.assert_allclose(np.asarray(grad), ref_grad, rtol=1e-4, atol=1e-6)


def test_wpo_without_gaussian_params_raises():
    """wpo needs dist_old / dist_new; a missing one is a ValueError, not a silent zero."""
    with pytest.raises(ValueError, match="dist_old"):
        _loss("wpo", LOGP)


def test_wpo_penalty_zero_at_identity_positive_elsewhere():
    """The W2^2 penalty is 0 with zero gradient (mean and std) when new == old, > 0 otherwise."""

    def pen(mu1, s1):
        return _wpo_loss(mu1, s1, mu0=_MU0, s0=_S0)[1]["penalty"]

    mu0, s0 = jnp.asarray(_MU0), jnp.asarray(_S0)
    assert float(pen(mu0, s0)) == 0.0
    gm, gs = jax.grad(pen, argnums=(0, 1))(mu0, s0)
    assert np.all(np.asarray(gm) == 0.0) and np.all(np.asarray(gs) == 0.0)
    for d in (-1.0, -0.1, 0.1, 1.0):
        assert float(pen(mu0 + d, s0)) > 0.0
        assert float(pen(mu0, s0 * math.exp(d))) > 0.0


# ---- clip sign logic ----------------------------------------------------------------------------


@pytest.mark.parametrize("algo,sqrt_var", [("ppo", False), ("bppo", True)])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_clip_zeroes_grad_only_on_the_clipped_side(algo, sqrt_var, sign):
    """PPO clips r, BPPO clips q = sqrt(r).  For A > 0 the grad is exactly 0 once v > 1+eps and
    nonzero just inside (v = (1+eps)*0.99); for A < 0 exactly 0 once v < 1-eps, nonzero just
    inside.  On the opposite side (A > 0 with v < 1-eps, A < 0 with v > 1+eps) the clip does not
    act and the gradient is the unclipped v*A (PPO: rA, BPPO: qA)."""
    if sign > 0:  # clipped: v > 1.2 (just, far); inside: just below 1.2; other side: v < 0.8
        v = np.array([1.2 * 1.01, 1.2 * 1.3, 1.2 * 0.99, 0.8 * 0.9])
    else:  # clipped: v < 0.8 (just, far); inside: just above 0.8; other side: v > 1.2
        v = np.array([0.8 * 0.99, 0.8 * 0.7, 0.8 * 1.01, 1.2 * 1.1])
    log_r = 2 * np.log(v) if sqrt_var else np.log(v)
    logp_old = np.zeros(4, np.float32)
    logp = log_r.astype(np.float32)
    adv = np.full(4, sign, np.float32)
    g = _grad(algo, logp, logp_old, adv, beta=0.0)
    np.testing.assert_array_equal(g[:2], 0.0)  # clipped: exactly zero
    np.testing.assert_allclose(g[2:], -v[2:] * sign / 4, rtol=1e-5)  # unclipped: -(vA)/n
    assert np.all(g[2:] != 0.0)


def test_bppo_clip_range_in_r_is_squared():
    """BPPO clips r to [(1-eps)^2, (1+eps)^2]: at r = 1.3 (> 1.2 but < 1.44) with A > 0 PPO's grad
    is 0 while BPPO's is not; at r = 1.5 (> 1.44) both are 0."""
    adv = np.ones(1, np.float32)
    old = np.zeros(1, np.float32)
    g = lambda algo, r: _grad(algo, np.log([r]).astype(np.float32), old, adv, beta=0.0)[0]
    assert g("ppo", 1.3) == 0.0 and g("bppo", 1.3) != 0.0
    assert g("ppo", 1.5) == 0.0 and g("bppo", 1.5) == 0.0
    assert g("ppo", 0.7) != 0.0 and g("bppo", 0.7) != 0.0  # A > 0: lower side never clips


# ---- shared first step at r = 1 ----------------------------------------------------------------


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_all_surrogates_share_gradient_at_r_equal_one(algo):
    """At logp == logp_old every surrogate (PPO, BPPO, BTRPO, trpo_kl, vpg and every penalised
    variant, beta = 0.5) has d loss / d logp = -A/n: d(2qA) = d(rA) = A dlogp and every penalty
    is flat at r = 1."""
    adv = np.array([1.3, -0.7, 0.2, -2.1, 0.9], np.float32)
    logp = np.array([-1.0, -0.3, -2.5, -0.8, -1.7], np.float32)
    kw = {}
    if algo == "wpo":
        mu, s = jnp.zeros((5, 2)), jnp.ones((5, 2))
        kw = dict(dist_old=(mu, s), dist_new=(mu, s))
    g = _grad(algo, logp, logp, adv, beta=BETA, **kw)
    np.testing.assert_allclose(g, -adv / 5, rtol=1e-6, atol=1e-8)


# ---- every penalty is a trust-region penalty ---------------------------------------------------

LOG_RS = (-3.0, -1.0, -0.1, 0.1, 1.0, 3.0)


@pytest.mark.parametrize("name", sorted(divergences.ESTIMATORS))
def test_divergence_estimators_zero_flat_at_one_and_positive_elsewhere(name):
    """Each per-sample estimator f(log r): f(0) = 0, f'(0) = 0 and f > 0 at log r = +-0.1, +-1,
    +-3."""
    f = divergences.ESTIMATORS[name]
    assert float(f(jnp.float32(0.0))) == 0.0
    assert float(jax.grad(f)(jnp.float32(0.0))) == 0.0
    vals = np.asarray(f(jnp.asarray(LOG_RS, jnp.float32)))
    assert np.all(vals > 0), dict(zip(LOG_RS, vals))


PENALISED = sorted(a for a, s in ALGOS.items() if s.penalty not in (None, "w2") and not a.endswith("_adaptive"))


def test_penalised_list_is_complete():
    """Guard: the parametrisation below covers btrpo, trpo_kl and every ppo_/bppo_ variant."""
    assert set(PENALISED) == {"btrpo", "trpo_kl", "bppo_kl", "bppo_bc"} | {f"ppo_{d}" for d in DIVS}


@pytest.mark.parametrize("algo", PENALISED)
def test_algo_penalty_zero_flat_at_one_and_positive_elsewhere(algo):
    """info['penalty'] of each penalised algo is 0 with zero gradient when logp == logp_old and
    > 0 when every sample has log r in {+-0.1, +-1, +-3} (and for the mixed hand batch)."""
    logp_old = np.array([-1.0, -0.4, -2.2], np.float32)
    adv = np.array([0.5, -1.0, 1.5], np.float32)

    def pen(lp):
        return _loss(algo, lp, logp_old, adv)[1]["penalty"]

    assert float(pen(jnp.asarray(logp_old))) == 0.0
    np.testing.assert_array_equal(np.asarray(jax.grad(pen)(jnp.asarray(logp_old))), 0.0)
    for lr in LOG_RS:
        assert float(pen(jnp.asarray(logp_old + np.float32(lr)))) > 0.0, lr
    assert float(_loss(algo, LOGP)[1]["penalty"]) > 0.0


# ---- clip fraction -----------------------------------------------------------------------------


@pytest.mark.parametrize("algo,expected", [("ppo", PPO_CLIPPED), ("ppo_kl", PPO_CLIPPED),
                                           ("wpo", PPO_CLIPPED), ("bppo", BPPO_CLIPPED),
                                           ("bppo_bc", BPPO_CLIPPED)])
def test_clip_frac_counts_active_clipped_branch(algo, expected):
    """clip_frac = share of samples whose clipped branch is active: 4/6 for the PPO clip on r and
    2/6 for the BPPO clip on q on the hand batch (A > 0 with r < 1-eps is NOT counted)."""
    kw = {}
    if algo == "wpo":
        mu, s = jnp.zeros((6, 1)), jnp.ones((6, 1))
        kw = dict(dist_old=(mu, s), dist_new=(mu, s))
    _, info = _loss(algo, LOGP, **kw)
    assert float(info["clip_frac"]) == pytest.approx(expected.mean(), abs=1e-7)


@pytest.mark.parametrize("algo", ["ppo", "bppo"])
def test_clip_frac_equals_share_of_zero_gradients(algo):
    """For a clipped surrogate (A != 0 everywhere) a sample counts in clip_frac exactly when its
    gradient is zero: the diagnostic and the optimisation agree."""
    g = _grad(algo, LOGP, beta=0.0)
    _, info = _loss(algo, LOGP, beta=0.0)
    assert float(info["clip_frac"]) == pytest.approx(np.mean(g == 0.0), abs=1e-7)


def test_clip_frac_zero_advantage_never_counts():
    """A = 0 samples are never counted as clipped, whatever the ratio."""
    logp = np.log([2.0, 0.3, 1.0]).astype(np.float32)
    _, info = _loss("ppo", logp, np.zeros(3, np.float32), np.zeros(3, np.float32))
    assert float(info["clip_frac"]) == 0.0


# ---- ratio diagnostics -------------------------------------------------------------------------


def test_ratio_diagnostics_on_hand_batch():
    """Batch statistics (input [2, 5], flattened): mean/max/min of r and log r exact,
    p99 equal to numpy.quantile (linear interpolation), kl = mean k3, bc = mean sqrt(r),
    h2 = 1 - bc and clip_frac of the PPO clip (4 of 10)."""
    log_r = np.array([[0.1, -0.2, 0.35, 1.0, -0.5], [0.0, 0.05, -1.5, 0.15, 0.25]], np.float32)
    adv = np.array([[1, 1, 1, 1, 1], [-1, -1, -1, -1, 1]], np.float32)
    # clip (eps 0.2) active: r=e^.35, e^1, e^.25 (A>0), r=e^-1.5 (A<0); e^-0.5 with A>0 not
    logp_old = np.full((2, 5), -1.3, np.float32)
    logp = logp_old + log_r
    d = ratio_diagnostics("ppo", jnp.asarray(logp), jnp.asarray(logp_old), jnp.asarray(adv), EPS)
    x = (logp.astype(np.float64) - logp_old.astype(np.float64)).ravel()
    r = np.exp(x)
    np.testing.assert_allclose(float(d["ratio_max"]), math.exp(1.0), rtol=1e-6)
    np.testing.assert_allclose(float(d["ratio_min"]), math.exp(-1.5), rtol=1e-6)
    np.testing.assert_allclose(float(d["logr_max"]), 1.0, rtol=1e-6)
    np.testing.assert_allclose(float(d["logr_min"]), -1.5, rtol=1e-6)
    np.testing.assert_allclose(float(d["ratio_mean"]), r.mean(), rtol=1e-5)
    np.testing.assert_allclose(float(d["logr_mean"]), x.mean(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(d["ratio_p99"]), np.quantile(r, 0.99), rtol=1e-5)
    np.testing.assert_allclose(float(d["logr_p99"]), np.quantile(x, 0.99), rtol=1e-5)
    # p99 of 10 values lies between the two largest
    assert np.sort(r)[-2] < float(d["ratio_p99"]) < r.max()
    np.testing.assert_allclose(float(d["kl"]), np.mean(r - 1 - x), rtol=1e-5)
    bc = np.mean(np.sqrt(r))
    np.testing.assert_allclose(float(d["bc"]), bc, rtol=1e-5)
    np.testing.assert_allclose(float(d["h2"]), 1 - bc, rtol=1e-4, atol=1e-6)
    assert float(d["clip_frac"]) == pytest.approx(0.4, abs=1e-7)


def test_ratio_diagnostics_bppo_clip_frac_uses_q():
    """For bppo the diagnostic clip fraction uses q: r = e^0.35 (q = 1.191 < 1.2) is not clipped,
    r = e^1 (q = 1.649) is, with A > 0."""
    logp = np.array([0.35, 1.0], np.float32)
    d = ratio_diagnostics("bppo", jnp.asarray(logp), jnp.zeros(2), jnp.ones(2), EPS)
    assert float(d["clip_frac"]) == pytest.approx(0.5, abs=1e-7)


# ---- errors ------------------------------------------------------------------------------------


def test_unknown_algo_raises_with_allowed_list():
    """An unknown id is a ValueError naming it and listing every allowed id."""
    with pytest.raises(ValueError) as e:
        surrogates.get("ppo_typo")
    msg = str(e.value)
    assert "ppo_typo" in msg and "allowed" in msg
    for algo in ALGOS:
        assert algo in msg
    with pytest.raises(ValueError, match="allowed"):
        _loss("not_an_algo", LOGP)


def test_trpo_rows_are_natural_steps_without_a_penalty():
    """'trpo' is real TRPO (``rules.natural.NaturalStep`` under a KL trust region) and 'btrpo_natural'
    its H^2 variant: no penalty in the objective; the adaptive rows are their base rows'
    surrogates."""
    from overlap_jax.run import config, rows as rows_lib
    from overlap_jax.core.constraints import HELLINGER, KL

    t, b = ALGOS["trpo"], ALGOS["btrpo_natural"]
    assert (t.base, t.penalty, t.rule, t.constraint) == ("ratio", None, "natural", KL)
    assert (b.base, b.penalty, b.rule, b.constraint) == ("sqrt", None, "natural", HELLINGER)
    for a, base in (("btrpo_adaptive", "btrpo"), ("ppo_kl_adaptive", "ppo_kl")):
        assert (ALGOS[a].base, ALGOS[a].penalty, ALGOS[a].rule) == (ALGOS[base].base, ALGOS[base].penalty, "sgd")
    assert surrogates.get("bppo") is ALGOS["bppo"]
    cfg = config.load(["env=cartpole", "seeds=1", "beta=0.25", "sweep.algo=[ppo,btrpo]"])
    assert rows_lib.row_inputs(cfg, rows_lib.rows(cfg))[1].beta.tolist() == [0.25, 0.25]

