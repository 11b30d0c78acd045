"""inverse._decision: the probability that some zone has lost more than a threshold, against closed forms."""

import math
from statistics import NormalDist

import numpy as np
import pytest

import inverse
from inverse._decision import exceedance_probability, laplace_draws, zone_mean_losses
from inverse._uncertainty import Posterior


def test_zone_means_are_running_means_of_the_loss():
    f = np.array([[1.0, 0.8, 0.6, 1.0]])
    np.testing.assert_allclose(zone_mean_losses(f, 0.5, 1.0), [[0.1, 0.3, 0.2]])
    np.testing.assert_allclose(zone_mean_losses(f, 0.5, 0.1), 1.0 - f)  # at least one element
    np.testing.assert_allclose(zone_mean_losses(f, 0.5, 10.0), [[0.15]])  # at most the whole span


def _identification(mean, covariance, element_length=1.0):
    std = np.sqrt(np.diag(covariance))
    post = Posterior(std, mean - std, mean + std, 0.9, covariance, covariance, {}, (), ())
    return inverse.Identification(
        stiffness_factors=mean, std=std, lower=mean - std, upper=mean + std, level=0.9, history=np.zeros(1),
        start_histories=np.zeros((1, 1)), objective=0.0, vehicles=(), vehicle_estimates=(), road=None,
        road_std=None, noise=(), chi2_per_datum=(), element_length=element_length, threshold=0.05,
        converged=True, n_iterations=0, elapsed=0.0, params={}, posterior=post)


def test_laplace_probability_of_one_zone_is_the_normal_tail():
    # Two elements, one zone over both: mean loss 1 − (f₁ + f₂)/2 ~ N(0.2, (Σ₁₁ + Σ₂₂ + 2Σ₁₂)/4).
    mean = np.array([0.82, 0.78])
    cov = np.array([[0.03**2, 0.3 * 0.03 * 0.04], [0.3 * 0.03 * 0.04, 0.04**2]])
    sd = math.sqrt(cov.sum()) / 2
    for t in (0.15, 0.2, 0.25):
        exact = 1.0 - NormalDist(0.2, sd).cdf(t)
        n = 20000
        got = _identification(mean, cov).damage_probability(threshold=t, zone_length=2.0, n_draws=n, seed=1)
        # Monte Carlo: 4 standard errors √(p(1 − p)/n); the bounds [f_min, 1] lie > 5 σ away.
        assert abs(got - exact) < 4 * math.sqrt(exact * (1 - exact) / n) + 1e-12, (t, got, exact)


def test_a_healthy_posterior_gives_a_small_probability_and_a_damaged_one_a_large():
    healthy = _identification(np.full(20, 0.99), np.eye(20) * 0.01**2, element_length=0.5)
    damaged = _identification(np.r_[np.full(8, 0.99), np.full(4, 0.7), np.full(8, 0.99)], np.eye(20) * 0.01**2, 0.5)
    assert healthy.damage_probability(0.1) < 1e-3 < 0.999 < damaged.damage_probability(0.1)


def test_draws_respect_the_bounds_and_the_decision_refuses_bad_input():
    draws = laplace_draws(np.array([0.06, 0.99]), np.eye(2) * 0.05**2, 0.05, 1000, 0)
    assert draws.min() >= 0.05 and draws.max() <= 1.0
    with pytest.raises(ValueError, match="threshold: must lie in"):
        exceedance_probability(draws, 1.0, 1.5, 1.0)
    with pytest.raises(ValueError, match="zone_length: must be > 0"):
        exceedance_probability(draws, 1.0, 0.1, 0.0)
    with pytest.raises(ValueError, match="n_draws: must be an integer >= 1"):
        _identification(np.ones(2), np.eye(2) * 1e-4).damage_probability(n_draws=0)
