"""inverse.sample_posterior: NUTS draws from the identification posterior (blackjax).

On a 4-element bridge and one pass: with a flat likelihood the draws must
reproduce the prior in closed form (the log-Jacobian of the free → loss map
is what makes that density proper); with informative data the posterior is
close to Gaussian and must agree with the Laplace approximation (both runs
share one compiled sampler: same shapes); the preconditioner and the
highest-density intervals against closed forms; draws of an estimated road
and vehicle; bad input.
"""

import dataclasses
import math
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HC_VEHICLE, identification_at

import inverse
import vbijax as vb
from inverse._sampling import _chain

pytest.importorskip("blackjax")
# One worker runs this file's identifications and samplers: they share shapes, hence compiled programs
# (compilation is most of their cost), when they run in one process (pytest's --dist loadgroup).
pytestmark = pytest.mark.xdist_group("sampling")

BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)
L2 = 25.0  # prior std 0.2 per element's loss
MODEL = inverse.ModelSettings(dt=4e-3, n_modes=4)
ONE_STEP = inverse.Optimiser(max_iter=1, n_starts=1)


@pytest.fixture(scope="module")
def setup():
    beam = vb.Beam.uniform(n_elements=4, **BEAM)
    vehicle = vb.HalfCar(**HC_VEHICLE)
    return beam, vehicle


def _identify(beam, vehicle, record, l1=0.0):
    return inverse.identify(beam, vehicle, [record], regularisation=inverse.Regularisation(l2=L2, l1=l1),
                            model=MODEL, optimiser=inverse.Optimiser(n_starts=1), refit=False, progress=False)


@pytest.mark.slow
def test_flat_likelihood_gives_back_the_prior(setup):
    beam, vehicle = setup
    m = inverse.synthetic_measurement(beam, vehicle, 15.0, 4e-3, noise=0.0)
    # Noise so large that the data carry no information: the posterior is the prior. With the
    # L2 weight l2 and the sparsity weight l1 each loss ℓ ≥ 0 has the density
    # ∝ exp(−½·l2·ℓ² − l1·ℓ): a normal N(μ = −l1/l2, σ² = 1/l2) truncated to ℓ ≥ 0
    # (the bound 0.95 lies 6σ further: negligible).
    flat = inverse.Measurement(m.speed, m.dt, m.vehicle_acceleration, m.channels, noise=np.array([1e6, 1e6]))
    l1 = 2.5
    result = _identify(beam, vehicle, flat, l1=l1)
    compiled = _chain._cache_size()
    post = inverse.sample_posterior(result, n_samples=150, n_warmup=50, progress=False)
    # Warm-up and draws, block after block, run one compiled chain (none if the next test ran first).
    assert _chain._cache_size() - compiled <= 1
    loss = 1.0 - post.flat
    sigma, mu = 1.0 / np.sqrt(L2), -l1 / L2
    a = -mu / sigma
    phi, tail = np.exp(-0.5 * a * a) / np.sqrt(2 * np.pi), 0.5 * math.erfc(a / np.sqrt(2))
    lam = phi / tail
    mean, std = mu + sigma * lam, sigma * np.sqrt(1 + a * lam - lam * lam)
    # Pooled over 4 independent elements, 2 chains × 150 draws: standard errors ≈ 0.0030 (mean)
    # and 0.0021 (std) for independent draws; the tolerances (0.025, 0.02) are about 2 standard errors
    # at an effective sample size of 1/20. (The same draw counts as the next test: one compiled sampler.)
    assert abs(loss.mean() - mean) < 0.025
    assert abs(loss.std() - std) < 0.02
    assert np.all(loss >= 0) and np.all(loss < 0.95)
    # The 90 % highest-density interval of a loss whose density falls from ℓ = 0 is [0, q₀.₉]:
    # it reaches the healthy bound, which a central interval of the draws would exclude.
    q90 = mu + sigma * NormalDist().inv_cdf(1 - 0.1 * tail)
    assert np.all(post.upper == 1.0) and np.all(post.covers(np.ones(4)))
    np.testing.assert_allclose(post.lower, 1.0 - q90, atol=0.04)
    assert np.all(post.divergences == 0) and np.all(post.rhat < 1.1)
    assert post.samples.shape == (2, 150, 4) and post.road is None and post.vehicle is None


@pytest.mark.slow
def test_informative_data_agree_with_the_laplace_approximation(setup):
    beam, vehicle = setup
    factors = np.array([1.0, 0.7, 1.0, 1.0])
    record = inverse.synthetic_measurement(beam, vehicle, 15.0, 4e-3, factors=factors, noise=0.05,
                                           key=jax.random.PRNGKey(3), known_noise=True)
    result = _identify(beam, vehicle, record, l1=2.5)
    # The obvious call evaluates the optimum: log_density takes the natural unknowns result.params holds.
    u = np.asarray(result.params["damage"])
    at_optimum = -float(inverse.objective(result.problem, result.problem.free_from_natural(result.params)))
    jac = float(np.sum(np.log(np.cosh(u / (1.0 - result.problem.basis.lower)) ** -2)))
    assert float(inverse.log_density(result.problem, result.params)) == pytest.approx(at_optimum + jac, rel=1e-12)
    post = inverse.sample_posterior(result, n_samples=150, n_warmup=50, progress=False)
    # The damaged element is many standard deviations from the bound: a near-Gaussian
    # posterior, whose mean and spread the Laplace approximation gives to first order.
    j = 1
    assert abs(post.stiffness_factors[j] - result.stiffness_factors[j]) < 0.5 * result.std[j]
    assert 0.7 < post.std[j] / result.std[j] < 1.4
    assert post.covers(factors)[j]
    assert post.lower[j] < result.stiffness_factors[j] < post.upper[j]
    np.testing.assert_allclose(post.mean_loss(5.0, 10.0), 1.0 - post.flat[:, j])
    # The 30 % loss is many standard deviations above a 10 % threshold: both posteriors are sure of it.
    assert post.damage_probability(0.1) > 0.99 and result.damage_probability(0.1) > 0.99
    ax = inverse.plot_identification(result, factors, posterior=post).axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "posterior mean" in labels and "90 % interval (posterior draws)" in labels
    band = ax.collections[1].get_paths()[0].vertices[:, 1]  # the posterior band's outline
    np.testing.assert_allclose([band.min(), band.max()], [post.lower.min(), post.upper.max()])


def test_sample_posterior_bad_input(small_problem):
    # Every check runs before anything is traced: no simulation in this test.
    with pytest.raises(ValueError, match="level=None"):
        inverse.sample_posterior(identification_at(small_problem, None))
    with pytest.raises(ValueError, match="result: must be an inverse.Identification"):
        inverse.sample_posterior(object())
    with_posterior = identification_at(small_problem, object())
    with pytest.raises(ValueError, match="n_samples: must be an integer >= 2, got 1"):
        inverse.sample_posterior(with_posterior, n_samples=1)
    with pytest.raises(ValueError, match="max_tree_depth: must be <= 12"):
        inverse.sample_posterior(with_posterior, max_tree_depth=20)
    with pytest.raises(ValueError, match="level: must lie in"):
        inverse.sample_posterior(with_posterior, level=1.5)


@pytest.mark.slow
def test_the_laplace_covariance_takes_the_kinked_priors_by_their_variances(setup):
    from inverse._uncertainty import kink_curvature

    beam, vehicle = setup
    m = inverse.synthetic_measurement(beam, vehicle, 15.0, 4e-3, noise=0.0)
    flat = inverse.Measurement(m.speed, m.dt, m.vehicle_acceleration, m.channels, noise=np.array([1e6, 1e6]))
    # Default prior (TV 20, sparsity 50), data without information, all losses near zero: the smoothed
    # TV's curvature there would be tv/ε = 2·10⁴ per difference and the sparsity term's none; the Laplace
    # covariance takes the priors' own variances instead, 2/tv² and 1/l1².
    result = inverse.identify(beam, vehicle, [flat], model=MODEL, optimiser=ONE_STEP, refit=False, progress=False)
    post = result.posterior
    sd = post.slices["damage"]
    # Near zero loss, loss ≈ u: the damage block is the inverse of (l2 + l1²)·I + (tv²/2)·DᵀD (D the
    # neighbour differences); the data's weight (noise 10⁶) is negligible.
    D = np.diff(np.eye(4), axis=0)
    np.testing.assert_allclose(post.covariance[sd, sd],
                               np.linalg.inv((25.0 + 50.0**2) * np.eye(4) + 0.5 * 20.0**2 * D.T @ D), rtol=0.05)
    # What was added: that Gaussian's curvature less the smoothed TV's (tv/ε per difference).
    nat = {k: np.asarray(v) for k, v in result.params.items()}
    np.testing.assert_allclose(kink_curvature(result.problem, nat),
                               50.0**2 * np.eye(4) + (0.5 * 20.0**2 - 20.0 / 1e-3) * D.T @ D, rtol=0.05, atol=1.0)
    assert np.all(np.linalg.eigvalsh(post.covariance) > 0)


def test_highest_density_interval_of_known_draws():
    rng = np.random.default_rng(0)
    n = 20000
    gauss = 0.7 + 0.05 * rng.standard_normal(n)
    healthy = 1.0 - np.abs(0.03 * rng.standard_normal(n))  # a loss piled up at zero
    # Skewed, its long tail towards lower factors but far from the bound f_min = 0.05: no extension.
    skewed = 0.95 - rng.exponential(0.1, n).clip(max=0.6)
    draws = np.stack([gauss, healthy, skewed], axis=-1).reshape(2, n // 2, 3)
    one = np.ones(2)
    post = inverse.PosteriorSamples(samples=draws, stiffness_factors=draws.reshape(-1, 3).mean(0), road=None,
                                    vehicle=None, level=0.9, element_length=1.0, lower_bound=0.05,
                                    step_size=one, acceptance=one, divergences=one, mean_steps=one)
    lower, upper = post.interval()
    # Symmetric: the central interval, 0.7 ± 1.645σ (sampling error of a quantile ~0.001).
    np.testing.assert_allclose([lower[0], upper[0]], [0.7 - 1.645 * 0.05, 0.7 + 1.645 * 0.05], atol=0.004)
    # Half-normal at the bound: [1 − 1.645σ, 1].
    assert upper[1] == 1.0
    np.testing.assert_allclose(lower[1], 1.0 - 1.645 * 0.03, atol=0.002)
    # Exponential loss below 0.95: the interval [0.95 − q₀.₉, 0.95] (the density is highest at its top).
    np.testing.assert_allclose([lower[2], upper[2]], [0.95 - 0.1 * np.log(10.0), 0.95], atol=0.005)
    assert post.covers(np.array([0.7, 1.0, 0.9])).all() and not post.covers(np.array([0.55, 0.9, 0.3])).any()
    np.testing.assert_array_less(np.abs(post.rhat - 1.0), 0.01)  # independent draws


@pytest.mark.slow
def test_draws_of_the_estimated_road_and_vehicle(setup):
    beam, vehicle = setup
    road = vb.iso8608(jax.random.PRNGKey(5), "A", length=beam.length + 14.0, start=-7.0)
    record = inverse.synthetic_measurement(beam, vehicle, 20.0, 4e-3, road=road, noise=0.05,
                                           key=jax.random.PRNGKey(6), known_noise=True)
    estimate = inverse.RoadEstimate(spacing=1.0)
    body_mass = inverse.VehicleEstimate(("body_mass",))
    problem = inverse.build_problem(beam, vehicle, [record], estimate, vehicle_estimate=body_mass, model=MODEL)
    # Without a fit (the draws' shapes and units are the point): from the healthy bridge, the true road
    # (whitened) and the nominal vehicle, with the Laplace approximation there.
    nat = {"damage": np.zeros(problem.basis.n_basis), "vehicle": np.zeros((1, 1)),
           "road": estimate.whiten(np.asarray(road(problem.road_stations)))}
    result = dataclasses.replace(identification_at(problem), params=nat, posterior=inverse.laplace(problem, nat))
    post = inverse.sample_posterior(result, n_samples=6, n_warmup=0, max_tree_depth=3, progress=False)
    n_road = np.asarray(problem.road_stations).size
    assert post.road.shape == (2, 6, n_road) and post.vehicle.shape == (2, 6, 1, 1)
    # Draws in physical units: elevations (m) of a class A road, a body mass near its nominal value.
    assert np.all(np.abs(post.road) < 0.05)
    mass = post.vehicle[..., 0, 0] / HC_VEHICLE["body_mass"]
    assert np.all((mass > 0.5) & (mass < 2.0))


def test_log_density_takes_the_natural_unknowns(small_problem):
    """log_density(problem, params) with params as Identification.params holds them (weights u ≥ 0):
    −objective at the matching free point plus log|dw/du| = Σ log sech²(u/c), c = 1 − f_min."""
    u = np.array([0.0, 0.1, 0.2, 0.02])  # the healthy bound included: finite there
    c = 1.0 - small_problem.basis.lower
    jac = float(np.sum(np.log(np.cosh(u / c) ** -2)))
    free = small_problem.free_from_natural({"damage": jnp.asarray(u)})
    expected = -float(inverse.objective(small_problem, free)) + jac
    got = float(inverse.log_density(small_problem, {"damage": jnp.asarray(u)}))
    assert got == pytest.approx(expected, rel=1e-12)
    # The weights read as free variables would be another point: ~1e3 lower in log density here.
    as_free = small_problem.natural_from_free({"damage": jnp.asarray(u)})
    assert got - float(inverse.log_density(small_problem, as_free)) > 1.0
