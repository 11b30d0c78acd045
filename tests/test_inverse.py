"""inverse/: parametrisation, misfit, measurements, gradients and a small end-to-end identification."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inverse
from inverse import _optimise
import vbijax as vb

from conftest import HC_VEHICLE
from finite_differences import assert_directional_derivative, unit

# A small identification model: short runs, few unknowns, quick to compile.
SMALL_BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)


@pytest.fixture(scope="module")
def small_beam():
    return vb.Beam.uniform(n_elements=12, **SMALL_BEAM)


@pytest.fixture(scope="module")
def vehicle():
    return vb.HalfCar(**HC_VEHICLE)


# --------------------------------------------------------------------------- damage field
def test_bsplines_are_a_partition_of_unity_and_healthy_at_zero(small_beam):
    basis = inverse.DamageBasis.bsplines(small_beam, n_basis=6, degree=2)
    # Element averages of a partition of unity sum to one in every element.
    np.testing.assert_allclose(basis.matrix.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(basis.factors_from_weights(jnp.zeros(6))), 1.0)


def test_factors_stay_in_bounds_and_free_inverts_weights(small_beam):
    basis = inverse.DamageBasis.bumps(small_beam, n_basis=5, bounds=(0.2, 1.0))
    z = jnp.linspace(-3.0, 30.0, 5)
    f = np.asarray(basis.factors(z))
    assert np.all(f >= 0.2 - 1e-12) and np.all(f <= 1.0)  # tanh saturates to the bound in float64
    u = jnp.asarray([1e-3, 0.05, 0.3, 1.0, 4.0])
    np.testing.assert_allclose(np.asarray(basis.weights(basis.free(u))), np.asarray(u), rtol=1e-12)
    # For small losses the map is the identity: loss ≈ B u.
    small = jnp.full(5, 1e-4)
    np.testing.assert_allclose(np.asarray(basis.loss_from_weights(small)), basis.matrix @ np.asarray(small),
                               rtol=1e-6)


def test_bounds_that_exclude_the_healthy_state_are_refused(small_beam):
    with pytest.raises(ValueError, match="exclude the healthy state"):
        inverse.DamageBasis.bsplines(small_beam, bounds=(0.1, 0.9))
    with pytest.raises(ValueError, match="lower bound"):
        inverse.DamageBasis.elements(small_beam, bounds=(0.0, 1.0))


def test_regularisation_penalties():
    f = jnp.asarray([1.0, 0.7, 0.7, 1.0])
    assert float(inverse.Regularisation(l2=2.0).penalty(f)) == pytest.approx(0.5 * 2.0 * 2 * 0.09)
    # Smoothed total variation → tv · Σ|Δf| for ε ≪ |Δf|.
    tv = float(inverse.Regularisation(tv=1.0, tv_smoothing=1e-9).penalty(f))
    assert tv == pytest.approx(0.6, rel=1e-6)
    with pytest.raises(ValueError, match="Regularisation.l2"):
        inverse.Regularisation(l2=-1.0)
    # Sparsity: l1 · Σ loss (an exponential prior on each loss), scalar or one weight per element.
    assert float(inverse.Regularisation(l1=3.0).penalty(f)) == pytest.approx(3.0 * 0.6)
    per = inverse.Regularisation(l1=[0.0, 0.0, 5.0, 1.0])
    assert per.l1 == (0.0, 0.0, 5.0, 1.0) and hash(per)  # static configuration of the objective
    assert float(per.penalty(f)) == pytest.approx(5.0 * 0.3)
    with pytest.raises(ValueError, match="Regularisation.l1"):
        inverse.Regularisation(l1=-1.0)
    with pytest.raises(ValueError, match="Regularisation.l1"):
        inverse.Regularisation(l1=[1.0, float("nan")])
    with pytest.raises(ValueError, match="Regularisation.l1: 2 weights for 4 elements"):
        inverse.Regularisation(l1=[1.0, 1.0]).penalty(f)


def test_refit_releases_the_found_zones_widened_by_the_margin():
    from types import SimpleNamespace

    from inverse._identify import _released_elements

    f = np.ones(10)
    f[3:5] = 0.7
    f[9] = 0.9

    def problem(l1):
        return SimpleNamespace(sparsity=inverse.Regularisation(l1=l1).sparsity(10), natural_from_free=lambda z: z,
                               factors=lambda nat: nat)

    released = _released_elements(problem(50.0), f, threshold=0.05)
    np.testing.assert_array_equal(np.flatnonzero(released), [1, 2, 3, 4, 5, 6, 7, 8, 9])
    assert _released_elements(problem(0.0), f, threshold=0.05) is None  # no sparsity weight: nothing to refit
    assert _released_elements(problem(50.0), np.ones(10), threshold=0.05) is None  # no zone


def test_zones_are_contiguous_runs_above_the_threshold():
    f = np.ones(10)
    f[2:4] = 0.7
    f[7] = 0.93
    zones = inverse.find_zones(f, 10.0, threshold=0.05)
    assert zones == [(2.0, 4.0, pytest.approx(0.3)), (7.0, 8.0, pytest.approx(0.07))]
    assert inverse.find_zones(np.ones(10), 10.0) == []


# --------------------------------------------------------------------------- misfit
def test_full_band_frequency_misfit_equals_time_misfit_parseval():
    rng = np.random.default_rng(0)
    for n in (64, 65):  # even and odd lengths (Nyquist bin present or not)
        r = jnp.asarray(rng.normal(size=(n, 2)))
        spec = inverse.Misfit("frequency").transform(r, 1e-3)
        np.testing.assert_allclose(float(jnp.sum(spec**2)), float(jnp.sum(r**2)), rtol=1e-12)


def test_band_limited_misfit_keeps_white_noise_unit_variance():
    # The orthonormal DFT maps white N(0, 1) residuals to N(0, 1) coefficients.
    r = jax.random.normal(jax.random.PRNGKey(1), (4096, 1), dtype=jnp.float64)
    spec = np.asarray(inverse.Misfit("frequency", band=(10.0, 200.0)).transform(r, 1e-3))
    # Var of a χ² mean over m ≈ 2·(200−10)·4.096 ≈ 1556 coefficients: std ≈ √(2/m) ≈ 0.036.
    assert np.mean(spec**2) == pytest.approx(1.0, abs=4 * np.sqrt(2 / spec.size))


def test_band_without_bins_is_refused():
    with pytest.raises(ValueError, match="band: .* holds no DFT bin"):
        inverse.Misfit("frequency", band=(0.01, 0.02)).bins(100, 1e-3)


# --------------------------------------------------------------------------- measurements
def test_noise_estimate_from_second_differences():
    t = np.arange(20000) * 1e-3
    signal = np.sin(2 * np.pi * 2.0 * t)[:, None]
    noisy = signal + 0.01 * np.random.default_rng(2).normal(size=signal.shape)
    # MAD of n ≈ 2·10⁴ second differences: relative error ≈ 1.1/√n ≈ 1 %.
    assert inverse.estimate_noise(noisy)[0] == pytest.approx(0.01, rel=0.05)


def test_resampling_keeps_a_slow_signal_and_reports_the_filtered_noise():
    dt = 5e-4
    t = np.arange(40001) * dt
    acc = np.stack([np.sin(2 * np.pi * 3.0 * t), np.cos(2 * np.pi * 1.0 * t)], axis=1)
    m = inverse.Measurement(10.0, dt, acc, ("bounce", "pitch"), noise=[0.1, 0.1])
    r = m.resample(1e-3)
    expected = np.stack([np.sin(2 * np.pi * 3.0 * r.t), np.cos(2 * np.pi * 1.0 * r.t)], axis=1)
    np.testing.assert_allclose(r.vehicle_acceleration, expected, atol=1e-4)
    # The reported noise is what is left of white noise after the anti-alias filter:
    # about 1/√2 of it for half the bandwidth (less the filter's transition band).
    white = 0.1 * np.random.default_rng(4).normal(size=acc.shape)
    filtered = inverse.Measurement(10.0, dt, white, ("bounce", "pitch")).resample(1e-3).vehicle_acceleration
    # Std of a std estimate from n = 2·10⁴ samples: ≈ 1/√(2n) = 0.5 %.
    np.testing.assert_allclose(r.noise, np.std(filtered[100:-100], axis=0), rtol=0.03)
    assert 0.6 < r.noise[0] / 0.1 < 1 / np.sqrt(2)
    with pytest.raises(ValueError, match="cannot be resampled to the finer model step"):
        m.resample(1e-4)


def test_csv_and_npz_round_trip(tmp_path):
    acc = np.random.default_rng(3).normal(size=(50, 2))
    m = inverse.Measurement(9.0, 1e-3, acc, ("bounce", "pitch"))
    m.save_csv(tmp_path / "m.csv")
    back = inverse.load_csv(tmp_path / "m.csv", 9.0)
    np.testing.assert_allclose(back.vehicle_acceleration, acc, rtol=1e-15)
    assert back.channels == ("bounce", "pitch") and back.dt == pytest.approx(1e-3)
    m.save_npz(tmp_path / "m.npz")
    back = inverse.load_npz(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.vehicle_acceleration, acc)
    assert back.speed == 9.0


@pytest.mark.parametrize("text, message", [
    ("time,bounce\n0,1\n0.002,2\n0.001,3\n", "times must increase strictly"),
    ("time,bounce\n0,1\n0.001,nan\n0.002,3\n", "NaN"),
    ("t,bounce\n0,1\n0.001,2\n", "time_column: 'time' is not in the header"),
    ("time,bounce\n0,1\n0.001,x\n", "row 2, column 'bounce'"),
])
def test_bad_csv_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        inverse.load_csv(path, 10.0)


def test_missing_columns_are_named(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("time,bounce\n0,1\n0.001,2\n0.002,3\n")
    with pytest.raises(ValueError, match=r"channels: \['pitch'\] not in the header"):
        inverse.load_csv(path, 10.0, channels=("bounce", "pitch"))


# --------------------------------------------------------------------------- identify: bad input
@pytest.fixture(scope="module")
def record(small_beam, vehicle):
    f = vb.zone_factors(small_beam, start=10.0, end=12.5, loss=0.3)
    return inverse.synthetic_measurement(small_beam, vehicle, 10.0, 2e-3, factors=f, noise=0.02,
                                         key=jax.random.PRNGKey(0), known_noise=True)


@pytest.mark.slow
def test_identify_bad_input(small_beam, vehicle, record):
    with pytest.raises(ValueError, match="measurements: zero passes"):
        inverse.identify(small_beam, vehicle, [])
    short = inverse.Measurement(record.speed, record.dt, record.vehicle_acceleration[: record.n_samples // 2],
                                record.channels)
    with pytest.raises(ValueError, match=r"measurements\[0\].vehicle_acceleration: the record covers .* at least 90"):
        inverse.identify(small_beam, vehicle, [short])
    wrong = inverse.Measurement(record.speed, record.dt, record.vehicle_acceleration, ("bounce", "roll"))
    with pytest.raises(ValueError, match=r"measurements\[0\].channels: \['roll'\] not among the vehicle's DOFs"):
        inverse.identify(small_beam, vehicle, [wrong])
    with pytest.raises(ValueError, match=r"measurements\[0\].dt: the record's step 0.002 s is not a whole multiple "
                                         r"of the model step dt = 0.0015 s; give a model dt that divides it \(e.g. 0.001 s\)"):
        inverse.identify(small_beam, vehicle, [record], dt=1.5e-3)
    with pytest.raises(ValueError, match="exclude the healthy state"):
        inverse.identify(small_beam, vehicle, [record], bounds=(0.1, 0.95))
    with pytest.raises(ValueError, match="identification model must be the healthy beam"):
        inverse.identify(small_beam.with_stiffness_factors(np.full(12, 0.9)), vehicle, [record])
    with pytest.raises(ValueError, match="vehicle_acceleration: holds 1 non-finite"):
        inverse.Measurement(10.0, 1e-3, np.array([[0.0], [np.nan], [1.0]]))


# --------------------------------------------------------------------------- gradients
@pytest.fixture(scope="module")
def problem(small_beam, vehicle, record):
    """One pass, four B-spline damage weights, the L2 prior: a small identification objective."""
    basis = inverse.DamageBasis.bsplines(small_beam, n_basis=4)
    info = inverse._loss.PassInfo(record.speed, 0, (0, 1), record.n_samples,
                                  (record.n_samples - 1) * record.dt)
    return inverse.Problem(beam=small_beam, vehicles=(vehicle,), road=None,
                        records=(jnp.asarray(record.vehicle_acceleration),),
                sigmas=(jnp.asarray(record.noise),), basis=basis, vehicle_nominal=None, road_stations=None,
                passes=(info,), groups=inverse._loss.pass_groups((info,), (vehicle,)),
                misfit=inverse.Misfit("time"), regularisation=inverse.Regularisation(l2=1.0),
                vehicle_estimate=None, road_estimate=None, dt=record.dt, n_modes=None,
                integrator=vb.HHT(), contact=vb.LinearContact())


@pytest.mark.slow
def test_objective_gradient_equals_central_differences(problem):
    # The objective is what the optimiser sees: ½χ² of the residuals plus the prior.
    p, basis = problem, problem.basis
    z = basis.free(jnp.asarray([0.05, 0.1, 0.2, 0.02]))
    fun = jax.jit(lambda x: inverse.objective(p, {"damage": x}))
    g = np.asarray(jax.grad(lambda x: inverse.objective(p, {"damage": x}))(z))
    # Richardson at h = 1e-3 in the free variables; its bound holds the objective's round-off floor
    # (5e-10 of its value measured here; tests/finite_differences.py), which a plain central
    # difference at h = 1e-5 amplifies to 1e-5 of the gradient.
    for i in range(4):
        assert_directional_derivative(g[i], fun, z, unit(z, i), 1e-3, what=i, scale=float(np.max(np.abs(g))))


def test_log_density_takes_the_natural_unknowns(problem):
    """log_density(problem, params) with params as Identification.params holds them (weights u ≥ 0):
    −objective at the matching free point plus log|dw/du| = Σ log sech²(u/c), c = 1 − f_min."""
    u = np.array([0.0, 0.1, 0.2, 0.02])  # the healthy bound included: finite there
    c = 1.0 - problem.basis.lower
    jac = float(np.sum(np.log(np.cosh(u / c) ** -2)))
    free = problem.free_from_natural({"damage": jnp.asarray(u)})
    expected = -float(inverse.objective(problem, free)) + jac
    got = float(inverse.log_density(problem, {"damage": jnp.asarray(u)}))
    assert got == pytest.approx(expected, rel=1e-12)
    # The weights read as free variables would be another point: ~1e3 lower in log density here.
    assert got - float(inverse.log_density(problem, problem.natural_from_free({"damage": jnp.asarray(u)}))) > 1.0


# --------------------------------------------------------------------------- end to end
# One identification (each costs ~30 s, mostly compilation): notebook 04 runs the plain path.
@pytest.mark.slow
def test_a_wrong_vehicle_mass_is_calibrated_and_the_zone_still_found(small_beam, vehicle):
    """Data from a finer beam (24 elements) than the one identified (12), 5 % noise, two passes,
    and a nominal body mass 8 % off, estimated jointly."""
    fine = vb.Beam.uniform(n_elements=24, **SMALL_BEAM)
    le = small_beam.length / 12
    truth = vb.zone_factors(fine, start=5 * le, end=7 * le, loss=0.3)
    keys = jax.random.split(jax.random.PRNGKey(8), 2)
    # dt = 2 ms for data and model: half the steps of Abuodeh & Redmond's 1 ms, same physics below ~50 Hz.
    data = [inverse.synthetic_measurement(fine, vehicle, s, 2e-3, factors=truth, noise=0.05, key=k)
            for s, k in zip((8.0, 12.0), keys)]
    nominal = dataclasses.replace(vehicle, body_mass=vehicle.body_mass * 1.08)  # known to ±10 %
    compiled = _optimise._step._cache_size()
    result = inverse.identify(small_beam, nominal, data, dt=2e-3, vehicle_estimate=("body_mass",), n_starts=1,
                              max_iter=60, progress=False)
    # Calibration, fit and refit run one compiled optimiser step (the calibration holds the
    # damage through its preconditioner instead of compiling an objective of its own).
    assert _optimise._step._cache_size() - compiled <= 1
    mass, rel_std = result.vehicle_estimates[0]["body_mass"]
    # The body mass is what the bounce record pins down best: recovered to its (small) posterior std.
    assert mass == pytest.approx(vehicle.body_mass, rel=max(3 * rel_std, 0.01))
    zones = result.zones(threshold=0.1)
    assert len(zones) == 1
    start, end, loss = zones[0]
    # Located to one element (1.775 m) of the true 5–7 element zone, severity to 10 points.
    assert 4 * le - 1e-9 <= start <= 6 * le + 1e-9 and 6 * le - 1e-9 <= end <= 8 * le + 1e-9
    assert loss == pytest.approx(0.3, abs=0.1)
    finite = result.history[np.isfinite(result.history)]
    # Decreasing, except where the refit restarts (its objective and start point differ).
    assert np.count_nonzero(np.diff(finite) > 1e-9) <= 1 and finite[-1] < finite[0]
    assert np.all(result.lower <= result.stiffness_factors) and np.all(result.stiffness_factors <= result.upper)
    # Whitened residuals: χ² per datum near 1 when model and noise level fit (model error ≲ noise).
    assert all(0.8 < c < 1.5 for c in result.chi2_per_datum)


@pytest.mark.slow
def test_default_modes_fit_a_beam_with_fewer_free_dofs(vehicle):
    # 8 elements have 16 free DOFs, fewer than the default 24 modes: all of them are used.
    beam = vb.Beam.uniform(n_elements=8, **SMALL_BEAM)
    m = inverse.synthetic_measurement(beam, vehicle, 10.0, 2e-3, noise=0.0)
    result = inverse.identify(beam, vehicle, [m], dt=2e-3, max_iter=2, n_starts=1, uncertainty=False, progress=False)
    assert result.stiffness_factors.shape == (8,)
    with pytest.raises(ValueError, match="n_modes: must be <= 16"):
        inverse.identify(beam, vehicle, [m], n_modes=24)


# --------------------------------------------------------------------------- multi-start optimiser
def _bowl(centre, params):
    return jnp.sum((params["x"] - centre) ** 2)


def _bowl_counted(centre, params):
    jax.debug.callback(_EVALUATIONS.append, params["x"])
    return _bowl(centre, params)


_EVALUATIONS = []


def test_hopeless_start_is_pruned_and_the_best_start_runs_on():
    # Adam at a small rate moves each start by ~0.05 per iteration: the far start gains
    # ~1.3 per iteration while ~170 behind, and cannot catch up in the 15 iterations.
    params0 = {"x": jnp.asarray([[2.0], [-10.0]])}
    adam = inverse.Optimizer("adam", max_iter=15, learning_rate=0.05, tol=1e-12)
    trace = inverse.minimise(_bowl, jnp.asarray(3.0), params0, adam, progress=False)
    assert trace.pruned.tolist() == [False, True]
    assert trace.iterations[1] < 8 and trace.iterations[0] == 15
    k = int(trace.iterations[1])
    # Frozen from the iteration it was pruned: its point and reported objective stay put.
    np.testing.assert_array_equal(trace.history[k + 1:-1, 1], trace.history[k, 1])
    kept = inverse.minimise(_bowl, jnp.asarray(3.0), params0, dataclasses.replace(adam, prune=False),
                            progress=False)
    assert not kept.pruned.any() and kept.iterations.tolist() == [15, 15]
    # The surviving start follows exactly the path it follows without pruning.
    np.testing.assert_array_equal(np.asarray(trace.params["x"][0]), np.asarray(kept.params["x"][0]))


def test_frozen_start_is_not_evaluated():
    _EVALUATIONS.clear()
    params0 = {"x": jnp.asarray([[3.0], [0.0]])}  # the first start is at its minimum: it stops at once
    adam = inverse.Optimizer("adam", max_iter=12, learning_rate=0.5, tol=1e-6, patience=1, prune=False)
    trace = inverse.minimise(_bowl_counted, jnp.asarray(3.0), params0, adam, progress=False)
    jax.effects_barrier()
    assert trace.converged[0] and trace.iterations[0] <= 2
    # Every iteration evaluates the running starts only (plus the two final evaluations of both).
    assert len(_EVALUATIONS) == int(trace.iterations.sum()) + 2


@pytest.mark.slow
def test_inactive_starts_are_never_evaluated_and_the_active_one_runs_as_if_alone():
    _EVALUATIONS.clear()
    centre = jnp.asarray([3.0, -2.0])
    params0 = {"x": jnp.asarray([[0.5, 0.5], [7.0, 7.0], [8.0, 8.0]])}
    lbfgs = inverse.Optimizer("lbfgs", max_iter=20, tol=1e-12)
    trace = inverse.minimise(_bowl_counted, centre, params0, lbfgs, active=[True, False, False], progress=False)
    jax.effects_barrier()
    seen = np.asarray(_EVALUATIONS).reshape(-1, 2)
    assert seen.size and not np.any(seen >= 7.0)  # no evaluation at (or from) the inactive starts
    assert trace.iterations[1:].tolist() == [0, 0] and np.all(np.isinf(trace.values[1:]))
    np.testing.assert_array_equal(np.asarray(trace.params["x"][1:]), np.asarray(params0["x"][1:]))
    alone = inverse.minimise(_bowl, centre, {"x": params0["x"][:1]}, lbfgs, progress=False)
    np.testing.assert_allclose(np.asarray(trace.params["x"][0]), np.asarray(alone.params["x"][0]), rtol=1e-12)
    # L-BFGS's final objective is the line search's value at the final point.
    assert trace.values[0] == pytest.approx(float(_bowl(centre, {"x": trace.params["x"][0]})), rel=1e-12, abs=1e-300)
    # Adam's final objective is evaluated for the active start alone.
    _EVALUATIONS.clear()
    adam = inverse.Optimizer("adam", max_iter=5, learning_rate=0.1, tol=1e-12)
    trace = inverse.minimise(_bowl_counted, centre, params0, adam, active=[True, False, False], progress=False)
    jax.effects_barrier()
    seen = np.asarray(_EVALUATIONS).reshape(-1, 2)
    assert len(seen) == 6 and not np.any(seen >= 7.0) and np.all(np.isinf(trace.values[1:]))
    assert trace.values[0] == pytest.approx(float(_bowl(centre, {"x": trace.params["x"][0]})), rel=1e-12)
    with pytest.raises(ValueError, match="active"):
        inverse.minimise(_bowl, centre, params0, lbfgs, active=[False, False, False], progress=False)
    with pytest.raises(ValueError, match="active"):
        inverse.minimise(_bowl, centre, params0, lbfgs, active=[True], progress=False)


def test_a_singular_preconditioner_holds_its_null_space():
    # x = x0 + C ξ with C = diag(1, 0): the second coordinate stays at x0 while the first is fitted.
    centre = jnp.asarray([3.0, -2.0])
    x0 = {"x": jnp.asarray([0.0, 0.5])}
    c = np.diag([1.0, 0.0])
    trace = inverse.minimise(_bowl, centre, {"x": jnp.asarray([[0.0, 0.5]])}, inverse.Optimizer(max_iter=20),
                             precondition=(x0, c), progress=False)
    np.testing.assert_allclose(np.asarray(trace.params["x"][0]), [3.0, 0.5], atol=1e-8)


def test_optimizer_prune_must_be_bool():
    with pytest.raises(ValueError, match="optimizer.prune"):
        inverse.Optimizer(prune="yes")
