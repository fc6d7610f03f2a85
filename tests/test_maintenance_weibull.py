"""The discretized Weibull law against SciPy, and the pure reward function 1 - eta."""

import math

import numpy as np
import pytest
from scipy import stats

from bellmanrl.maintenance.weibull import (
    age_cap,
    expected_one_minus_eta,
    hazard,
    one_minus_eta,
    pmf,
    sample_failure_step,
    survival,
)

LAWS = [(2.0, 4.0), (2.0, 8.0), (0.7, 3.0), (3.5, 12.0)]


@pytest.mark.parametrize("shape,scale", LAWS)
def test_pmf_survival_hazard_match_scipy(shape, scale):
    law = stats.weibull_min(c=shape, scale=scale)
    n = np.arange(0, 60)
    np.testing.assert_allclose(survival(n, shape, scale), law.sf(n), rtol=1e-12, atol=1e-300)
    # P(f = n) = P(n - 1 < X <= n) for the failure step f = ceil(X)
    np.testing.assert_allclose(pmf(n[1:], shape, scale), law.cdf(n[1:]) - law.cdf(n[1:] - 1), atol=1e-14)
    assert pmf(0, shape, scale) == 0.0
    assert pmf(np.arange(1, 2000), shape, scale).sum() == pytest.approx(1.0, abs=1e-12)
    # h(n) = P(f = n + 1 | f > n)
    m = n[:30]
    np.testing.assert_allclose(hazard(m, shape, scale), (law.sf(m) - law.sf(m + 1)) / law.sf(m), rtol=1e-8)


def test_hand_values_of_the_default_components():
    # c1: shape 2, scale 4. S(1) = exp(-1/16), h(0) = 1 - exp(-1/16) = 0.0605869...
    assert float(hazard(0, 2.0, 4.0)) == pytest.approx(1 - math.exp(-1 / 16), abs=1e-15)
    # h(3) = 1 - S(4)/S(3) = 1 - exp(-(16 - 9)/16)
    assert float(hazard(3, 2.0, 4.0)) == pytest.approx(1 - math.exp(-7 / 16), abs=1e-15)
    # the hazard of a wearing-out part (shape > 1) grows with age
    assert np.all(np.diff(hazard(np.arange(20), 2.0, 8.0)) > 0)
    # age caps of the defaults: P(f > cap) <= 1e-6 < P(f > cap - 1)
    assert age_cap(2.0, 4.0, 1e-6) == 15 and age_cap(2.0, 8.0, 1e-6) == 30
    assert survival(15, 2.0, 4.0) <= 1e-6 < survival(14, 2.0, 4.0)


def test_hazard_stays_accurate_where_survival_underflows():
    # S(300) for scale 4 underflows to 0 in double precision, the hazard must not become NaN.
    h = hazard(300, 2.0, 4.0)
    assert np.isfinite(h) and h == pytest.approx(1.0)


@pytest.mark.parametrize("shape,scale", [(2.0, 4.0), (2.0, 8.0)])
def test_sampling_follows_the_pmf(shape, scale):
    rng = np.random.default_rng(12345)
    draws = np.array([sample_failure_step(rng, shape, scale) for _ in range(20_000)])
    assert draws.min() >= 1
    top = int(np.quantile(draws, 0.99))
    observed = np.bincount(np.minimum(draws, top + 1), minlength=top + 2)[1:]
    expected = np.append(pmf(np.arange(1, top + 1), shape, scale), survival(top, shape, scale)) * draws.size
    assert stats.chisquare(observed, expected).pvalue > 1e-3
    assert draws.mean() == pytest.approx((pmf(np.arange(1, 500), shape, scale) * np.arange(1, 500)).sum(), rel=0.02)


def test_one_minus_eta_by_hand():
    assert one_minus_eta(7, 3) == pytest.approx(0.6)  # eta = (7 - 3) / (7 + 3) = 0.4
    assert one_minus_eta(4, 3) == pytest.approx(6 / 7)  # just before failure: the most
    assert one_minus_eta(5, 0) == 0.0  # a new component: maintenance earns nothing
    assert one_minus_eta(3, 3) == 0.0  # f <= l: eta = 1
    assert one_minus_eta(2, 3) == 0.0


@pytest.mark.parametrize("age", [1, 2, 3, 5, 9])
def test_expected_one_minus_eta_matches_brute_force(age):
    law = stats.weibull_min(c=2.0, scale=4.0)
    f = np.arange(age + 1, 400)
    p = (law.cdf(f) - law.cdf(f - 1)) / law.sf(age)
    assert expected_one_minus_eta(age, 2.0, 4.0) == pytest.approx(float(np.sum(p * 2 * age / (f + age))), rel=1e-10)
    assert expected_one_minus_eta(0, 2.0, 4.0) == 0.0
