"""The residual's delay search (issue 15: the FFT cost with exact re-evaluation) against the
direct correlation it replaces and against a brute-force search."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from throttlectl.evaluation import residual


def _correlation_delay(a_w, r_w, most, power):
    """The search as it was: every lag from scipy.signal.correlate (direct at these lengths)."""
    n = a_w.size

    def corr(x, y):
        return scipy.signal.correlate(x, y, mode="full")[n - 1:n + most]

    def tail(y):
        return np.cumsum(y)[::-1][:most + 1]

    if power == 2:
        cost = tail(r_w**2) - 2.0 * corr(a_w, r_w)
    else:
        cost = (-4.0 * corr(a_w**3, r_w) + 6.0 * corr(a_w**2, r_w**2)
                - 4.0 * corr(a_w, r_w**3) + tail(r_w**4))
    return int(np.argmin(cost))


def _signals(rng, n):
    t = np.arange(n) * 1e-3
    d = int(rng.integers(0, min(200, n)))
    r = 1.0 - np.exp(-t / 0.1) + 0.01 * rng.standard_normal(n)
    a = (np.concatenate([np.zeros(d), r[:n - d]])
         + 0.2 * np.sin(2 * np.pi * rng.uniform(1, 10) * t) * np.exp(-t))
    return a, r


@pytest.mark.parametrize("power", [2, 4])
def test_the_delay_is_the_direct_correlations_on_random_windows(power):
    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(3, 2500))
        a, r = _signals(rng, n)
        most = min(500, n - 1)
        assert residual._best_delay(a, r, most, power) == _correlation_delay(a, r, most, power)


@pytest.mark.parametrize("power", [2, 4])
def test_flat_costs_keep_the_first_delay(power):
    # All-zero signals: every delay costs exactly 0; np.argmin's first index, as before.
    z = np.zeros(800)
    _, r = _signals(np.random.default_rng(0), 800)
    assert residual._best_delay(z, z, 300, power) == _correlation_delay(z, z, 300, power) == 0
    assert residual._best_delay(r, z, 300, power) == _correlation_delay(r, z, 300, power)


def test_the_delay_minimises_the_brute_force_sum():
    rng = np.random.default_rng(3)
    for power in (2, 4):
        for n in (40, 600, 1500):
            a, r = _signals(rng, n)
            most = min(300, n - 1)
            brute = [np.sum((a - np.concatenate([np.zeros(j), r[:n - j]]))**power)
                     for j in range(most + 1)]
            got = residual._best_delay(a, r, most, power)
            assert brute[got] <= min(brute) * (1 + 1e-12) + 1e-15
