"""Unit tests of ``overlap_jax.core.gae`` (SPEC section 4: terminations and truncations kept apart).

The reference is a plain-Python double loop written here from the definition:
  delta_t = r_t + gamma * V_next - V(s_t), with V_next = 0 at a termination, V(final obs) at a
  truncation, V(s_{t+1}) otherwise (the last step bootstraps from V(s_T));
  A_t = delta_t + gamma * lam * A_{t+1}, the recursion cut at every episode end.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.core.gae import bootstrap_values, gae

from helpers import assert_close

GAMMA, LAM = 0.99, 0.95


def ref_gae(rewards, values, last_value, final_values, terminated, truncated, gamma, lam):
    """Independent loop reference, float64. Returns (advantages, returns)."""
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        running = 0.0
        for t in reversed(range(T)):
            if terminated[t, n]:  # true terminal: no bootstrap, episode ends
                v_next, cont = 0.0, 0.0
            elif truncated[t, n]:  # time limit: bootstrap from the final obs, episode ends
                v_next, cont = final_values[t, n], 0.0
            else:
                v_next = values[t + 1, n] if t + 1 < T else last_value[n]
                cont = 1.0
            delta = rewards[t, n] + gamma * v_next - values[t, n]
            running = delta + gamma * lam * cont * running
            adv[t, n] = running
    return adv, adv + values


def run_lib(rewards, values, last_value, final_values, terminated, truncated, gamma, lam,
            jit=False):
    def f(rw, v, lv, fv, term, trunc):
        nxt = bootstrap_values(v, lv, fv, trunc)
        return gae(rw, v, nxt, term, term | trunc, gamma, lam)

    f = jax.jit(f) if jit else f
    adv, ret = f(*(jnp.asarray(a, jnp.float32) for a in (rewards, values, last_value,
                                                          final_values)),
                 jnp.asarray(terminated), jnp.asarray(truncated))
    return np.asarray(adv), np.asarray(ret)


@pytest.fixture(scope="module")
def random_batch():
    """T=16, N=3 with mixed terminations/truncations, including: env 0 terminated at the last step,
    env 1 truncated at the last step, env 2 terminated AND truncated at one step (t=7), and env 2
    with no episode end at the last step (bootstraps from last_value)."""
    rng = np.random.default_rng(42)
    T, N = 16, 3
    rewards = rng.normal(size=(T, N)).astype(np.float32)
    values = rng.normal(size=(T, N)).astype(np.float32)
    last_value = rng.normal(size=N).astype(np.float32)
    final_values = rng.normal(loc=3.0, size=(T, N)).astype(np.float32)
    terminated = rng.random((T, N)) < 0.12
    truncated = (rng.random((T, N)) < 0.12) & ~terminated
    terminated[-1] = [True, False, False]
    truncated[-1] = [False, True, False]
    terminated[7, 2] = truncated[7, 2] = True
    # make sure the batch really mixes: some of each, in every env some continuing steps
    assert terminated[:-1].any() and truncated[:-1].any()
    assert (~(terminated | truncated)).sum(0).min() >= 5
    return rewards, values, last_value, final_values, terminated, truncated


def test_gae_matches_loop_reference(random_batch):
    """Advantages and returns equal the loop reference on the mixed random batch."""
    ref_adv, ref_ret = ref_gae(*(np.asarray(a, np.float64) if a.dtype != bool else a
                                 for a in random_batch), GAMMA, LAM)
    adv, ret = run_lib(*random_batch, GAMMA, LAM)
    assert adv.shape == ret.shape == (16, 3)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)


def test_gae_jit_matches_eager(random_batch):
    """The same numbers under jax.jit (gamma/lam as Python floats closed over), to float32
    rounding: eager ops and one fused program are two programs (helpers.py)."""
    a0, r0 = run_lib(*random_batch, GAMMA, LAM)
    a1, r1 = run_lib(*random_batch, GAMMA, LAM, jit=True)
    assert_close(a1, a0)
    assert_close(r1, r0)


def test_terminated_ignores_next_values_and_truncated_uses_them(random_batch):
    """Changing next_values where terminated changes nothing; changing them at a truncation (not
    terminated) changes exactly that step's advantage and the ones before it in the same episode
    (by gamma * dV at that step, times (gamma lam)^k earlier)."""
    rewards, values, last_value, final_values, terminated, truncated = random_batch
    nxt = np.asarray(bootstrap_values(*(jnp.asarray(a) for a in (values, last_value,
                                                                 final_values, truncated))))
    done = terminated | truncated
    base, _ = gae(*(jnp.asarray(a) for a in (rewards, values, nxt, terminated, done)), GAMMA, LAM)
    bumped = np.where(terminated, nxt + 1000.0, nxt).astype(np.float32)
    adv, _ = gae(*(jnp.asarray(a) for a in (rewards, values, bumped, terminated, done)),
                 GAMMA, LAM)
    np.testing.assert_array_equal(np.asarray(adv), np.asarray(base))

    # env 1 is truncated (not terminated) at the last step: bump its bootstrap by 1
    t_end = 15
    assert truncated[t_end, 1] and not terminated[t_end, 1]
    bumped = nxt.copy()
    bumped[t_end, 1] += 1.0
    adv, _ = gae(*(jnp.asarray(a) for a in (rewards, values, bumped, terminated, done)),
                 GAMMA, LAM)
    diff = np.asarray(adv) - np.asarray(base)
    start = max(t for t in range(t_end) if done[t, 1]) + 1  # first step of that last episode
    expected = np.zeros_like(diff)
    for t in range(start, t_end + 1):
        expected[t, 1] = GAMMA * (GAMMA * LAM) ** (t_end - t)
    np.testing.assert_allclose(diff, expected, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    "terminated,truncated,final,expected_adv",
    [
        # no episode end: deltas 1+0.9*1-0.5 = 1.4, 2+0.9*1.5-1 = 2.35, 3+0.9*2-1.5 = 3.3;
        # A2 = 3.3, A1 = 2.35 + 0.72*3.3 = 4.726, A0 = 1.4 + 0.72*4.726 = 4.80272
        ([0, 0, 0], [0, 0, 0], [0.0, 0.0, 0.0], [4.80272, 4.726, 3.3]),
        # truncated at t=0 (V_final 4), terminated at t=1, truncated at t=2 (V_final 10):
        # A0 = 1 + 0.9*4 - 0.5 = 4.1, A1 = 2 - 1 = 1.0, A2 = 3 + 0.9*10 - 1.5 = 10.5
        ([0, 1, 0], [1, 0, 1], [4.0, 0.0, 10.0], [4.1, 1.0, 10.5]),
        # terminated at t=1 only: A2 = 3.3, A1 = 1.0, A0 = 1.4 + 0.72*1.0 = 2.12
        ([0, 1, 0], [0, 0, 0], [0.0, 0.0, 0.0], [2.12, 1.0, 3.3]),
        # terminated and truncated at t=2 (termination wins: no bootstrap from V_final 10):
        # A2 = 3 - 1.5 = 1.5, A1 = 2.35 + 0.72*1.5 = 3.43, A0 = 1.4 + 0.72*3.43 = 3.8696
        ([0, 0, 1], [0, 0, 1], [0.0, 0.0, 10.0], [3.8696, 3.43, 1.5]),
    ],
    ids=["no-done", "trunc-term-trunc", "term-mid", "term+trunc-last"],
)
def test_gae_tiny_hand_case(terminated, truncated, final, expected_adv):
    """T=3, N=1, r = (1, 2, 3), V = (0.5, 1, 1.5), V(s_3) = 2, gamma 0.9, lam 0.8: exact hand
    numbers for advantages, and returns = advantages + values."""
    rewards = np.array([[1.0], [2.0], [3.0]], np.float32)
    values = np.array([[0.5], [1.0], [1.5]], np.float32)
    last_value = np.array([2.0], np.float32)
    term = np.array(terminated, bool)[:, None]
    trunc = np.array(truncated, bool)[:, None]
    fv = np.array(final, np.float32)[:, None]
    adv, ret = run_lib(rewards, values, last_value, fv, term, trunc, 0.9, 0.8)
    np.testing.assert_allclose(adv[:, 0], expected_adv, rtol=1e-5)
    np.testing.assert_allclose(ret[:, 0], np.array(expected_adv) + values[:, 0], rtol=1e-5)
    # the loop reference agrees with the hand numbers too
    ref_adv, _ = ref_gae(*(a.astype(np.float64) for a in (rewards, values, last_value, fv)),
                         term, trunc, 0.9, 0.8)
    np.testing.assert_allclose(ref_adv[:, 0], expected_adv, rtol=1e-12)


def test_gae_special_cases_lambda_zero_and_monte_carlo():
    """lam = 0 gives one-step TD errors; gamma = lam = 1 with no episode end and V(s_T) = 0 gives
    returns equal to the reward-to-go (Monte Carlo), independent of the values."""
    rng = np.random.default_rng(3)
    T, N = 8, 2
    rw = rng.normal(size=(T, N)).astype(np.float32)
    v = rng.normal(size=(T, N)).astype(np.float32)
    lv = rng.normal(size=N).astype(np.float32)
    no = np.zeros((T, N), bool)
    adv, _ = run_lib(rw, v, lv, np.zeros((T, N), np.float32), no, no, 0.9, 0.0)
    nxt = np.concatenate([v[1:], lv[None]], 0)
    np.testing.assert_allclose(adv, rw + 0.9 * nxt - v, rtol=1e-5, atol=1e-6)
    _, ret = run_lib(rw, v, np.zeros(N, np.float32), np.zeros((T, N), np.float32), no, no,
                     1.0, 1.0)
    np.testing.assert_allclose(ret, np.cumsum(rw[::-1], 0)[::-1], rtol=1e-5, atol=1e-5)


def test_bootstrap_values_hand_case():
    """next_values = V(s_{t+1}) shifted up with last_value at the end, replaced by V(final obs)
    exactly where truncated (including the last step)."""
    values = jnp.asarray([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]])
    last_value = jnp.asarray([4.0, 40.0])
    final_values = jnp.asarray([[-1.0, -10.0], [-2.0, -20.0], [-3.0, -30.0]])
    truncated = jnp.asarray([[False, True], [True, False], [False, True]])
    got = np.asarray(bootstrap_values(values, last_value, final_values, truncated))
    np.testing.assert_array_equal(got, [[2.0, -10.0], [-2.0, 30.0], [4.0, -30.0]])
