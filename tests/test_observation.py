"""inverse._observation: the model's response as a logger records it, and the default model step."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inverse
import vbijax as vb
from inverse import _observation as obs
from inverse._measurement import resample

from conftest import HC_VEHICLE


def test_point_samples_are_every_stride_th_step():
    history = jnp.arange(30.0).reshape(15, 2)
    np.testing.assert_array_equal(obs.observe(history, None, 3, 4), history[::3][:4])


def test_the_logger_filter_passes_its_band_and_stops_above_it():
    dt, cutoff = 2.5e-4, 250.0
    t = dt * np.arange(4000)
    taps = obs.logger_taps(cutoff, dt)
    low = obs.observe(jnp.sin(2 * np.pi * 20.0 * t)[:, None], taps, 4, 1000)
    high = obs.observe(jnp.sin(2 * np.pi * 600.0 * t)[:, None], taps, 4, 1000)
    inner = slice(50, 950)  # away from the reflected ends
    # A Blackman-windowed sinc: passband ripple and stopband leakage ~1e-4 of the amplitude.
    np.testing.assert_allclose(low[inner, 0], np.sin(2 * np.pi * 20.0 * t[::4][inner]), atol=2e-4)
    assert float(jnp.max(jnp.abs(high[inner]))) < 1e-3


def test_observing_at_the_record_nyquist_is_what_measurement_resample_records():
    # Measurement.resample is a logger with its cut-off at the new Nyquist frequency: the model's
    # response observed that way equals the resampled record to round-off.
    dt, stride = 2.5e-4, 4
    t = dt * np.arange(2001)
    history = np.stack([np.sin(2 * np.pi * 7.0 * t) + 0.1 * np.cos(2 * np.pi * 300.0 * t), t**2], axis=1)
    expected, _ = resample(history, dt, stride * dt)
    got = obs.observe(jnp.asarray(history), obs.logger_taps(0.5 / (stride * dt), dt), stride, expected.shape[0])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_common_step_of_mixed_rates():
    assert float(obs.common_step([5e-3, 2e-3, 1e-3, 5e-4])) == pytest.approx(5e-4, rel=1e-12)
    assert float(obs.common_step([1e-3, 1.5e-3])) == pytest.approx(5e-4, rel=1e-12)


def test_default_model_step_is_the_largest_within_the_phase_bound():
    hht = vb.HHT()
    f, duration = 15.4, 2.7  # the verification half car's rear axle hop, a 27 m crossing at 10 m/s
    dt = obs.default_model_step([1e-3, 5e-3], f, duration, hht)
    omega = 2 * np.pi * f
    k = round(1e-3 / dt)
    assert 1e-3 / dt == pytest.approx(k, rel=1e-12) and 5e-3 / dt == pytest.approx(5 * k, rel=1e-12)
    drift = lambda step: abs(hht.frequency_error(omega * step)) * omega * duration  # noqa: E731
    assert drift(dt) <= obs.PHASE_DRIFT < drift(1e-3 / (k - 1))


def _one_pass(record_dt=1e-3):
    """A six-element beam, the half car and one noise-free pass at 12 m/s sampled every ``record_dt`` s."""
    beam = vb.Beam.uniform(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=6, damping_ratio=0.03)
    car = vb.HalfCar(**HC_VEHICLE)
    return beam, car, inverse.synthetic_measurement(beam, car, 12.0, record_dt, noise=0.0)


def test_a_record_rate_that_is_no_multiple_of_the_model_step_is_refused():
    beam, car, m = _one_pass()
    with pytest.raises(ValueError, match=r"measurements\[0\].dt: the record's step 0.001 s is not a whole multiple "
                                         r"of the model step dt = 0.0003 s"):
        inverse.build_problem(beam, car, [m], model=inverse.ModelSettings(dt=3e-4))
    with pytest.raises(ValueError, match=r"cutoff: must be at most the record's Nyquist frequency 500 Hz"):
        inverse.Measurement(m.speed, m.dt, m.vehicle_acceleration, cutoff=800.0)


@pytest.mark.slow
def test_records_at_four_rates_fit_a_finer_model_than_their_steps():
    """Data from a finer model (dt 0.25 ms) decimated by four loggers to 2 kHz, 1 kHz, 500 Hz and 200 Hz, with a
    sensor floor; the identification model runs at its default step (finer than 1 ms) and compares each record
    at its own times: at the true bridge the whitened misfit is the noise alone (χ²/datum ≈ 1)."""
    beam = vb.Beam.uniform(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=8,
                           damping_ratio=0.03)
    car = vb.HalfCar(**HC_VEHICLE)
    sigma = np.array([0.01, 0.003])
    steps = (5e-4, 1e-3, 2e-3, 5e-3)
    # One crossing at 12 m/s logged four times (four loggers): one fine and one model simulation.
    fine = inverse.synthetic_measurement(beam, car, 12.0, 2.5e-4, noise=0.0, n_modes=12)
    data = []
    for i, step in enumerate(steps):
        logged = fine.resample(step)
        noise = np.asarray(jax.random.normal(jax.random.PRNGKey(i), logged.vehicle_acceleration.shape)) * sigma
        data.append(inverse.Measurement(12.0, step, logged.vehicle_acceleration + noise, logged.channels, sigma,
                                        cutoff=logged.cutoff))
    problem = inverse.build_problem(beam, car, data, model=inverse.ModelSettings(n_modes=12))
    assert problem.dt < 1e-3 and all(math.isclose(s / problem.dt, round(s / problem.dt)) for s in steps)
    healthy = {"damage": jnp.zeros(beam.n_elements)}
    for block, info in zip(problem.residual_blocks(healthy), problem.passes):
        chi2 = float(jnp.mean(block**2))
        assert 0.8 < chi2 < 1.25, (info.stride, chi2)


def _point_samples(beam, car, speed, fine_dt, record_dt, road):
    """Noise-free point samples (no logger filter) every ``record_dt`` of a run at ``fine_dt``, all modes."""
    res = vb.simulate(beam, car, speed=speed, dt=fine_dt, road=road, n_modes=None)
    every = round(record_dt / fine_dt)
    acc = np.asarray(res.vehicle_acceleration)[::every]
    return inverse.Measurement(speed, record_dt, acc, tuple(res.dof_names), np.ones(acc.shape[1]))


@pytest.mark.slow
def test_richardson_extrapolation_in_the_step_raises_the_order_of_the_models_response():
    # HHT-α is second order: halving the model step quarters the error of the logged response. Richardson's
    # (4·â(dt) − â(2dt))/3 cancels that dt² term, so the extrapolated error falls at least as dt³ (an eighth per
    # halving), below the plain one at the same dt by a factor that grows as dt falls. Truth: the same model at
    # dt/16 (its own error is 1/256 of the plain error at dt = 1 ms, below what is measured here).
    beam = vb.Beam.uniform(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=8, damping_ratio=0.03)
    car = vb.HalfCar(**HC_VEHICLE)
    road = vb.iso8608(jax.random.PRNGKey(4), "B", length=40.0, start=-10.0)
    record = _point_samples(beam, car, 10.0, 6.25e-5, 4e-3, road)
    healthy = {"damage": jnp.zeros(beam.n_elements)}
    errors = {}
    for extrapolate in (False, True):
        for dt in (1e-3, 5e-4):
            model = inverse.ModelSettings(dt=dt, n_modes=None, extrapolate=extrapolate)
            problem = inverse.build_problem(beam, car, [record], road, model=model)
            errors[extrapolate, dt] = float(jnp.sqrt(jnp.mean(problem.residual_blocks(healthy)[0] ** 2)))
    plain = errors[False, 1e-3] / errors[False, 5e-4]
    richardson = errors[True, 1e-3] / errors[True, 5e-4]
    assert 3.4 < plain < 4.6, errors  # 2^2, within the next term's O(ω dt)
    assert richardson > 7.0, errors  # 15.2 measured: the dt³ term is small here too
    # The gain grows as the step falls (2.7× at 1 ms, 10.4× at 0.5 ms measured).
    assert errors[True, 5e-4] < errors[False, 5e-4] / 5, errors


def test_extrapolation_needs_records_at_multiples_of_twice_the_step():
    beam, car, m = _one_pass()
    with pytest.raises(ValueError, match=r"measurements\[0\].dt: the record's step 0.001 s is not a whole multiple of "
                                         r"2·dt = 0.002 s, which model.extrapolate needs"):
        inverse.build_problem(beam, car, [m], model=inverse.ModelSettings(dt=1e-3, extrapolate=True))
    with pytest.raises(ValueError, match="model.extrapolate: must be True or False, got 'yes'"):
        inverse.ModelSettings(extrapolate="yes")
    # Without it the record is compared step by step at its own step.
    problem = inverse.build_problem(beam, car, [m], model=inverse.ModelSettings(dt=1e-3))
    assert problem.passes[0].stride == 1 and not problem.extrapolate
    # With it the default step is the largest within the phase bound whose double divides every record step.
    fine = _one_pass(5e-4)[2]
    plain = inverse.build_problem(beam, car, [fine]).dt
    paired = inverse.build_problem(beam, car, [fine], model=inverse.ModelSettings(extrapolate=True))
    k = 5e-4 / paired.dt
    assert abs(k - round(k)) < 1e-9 and round(k) % 2 == 0 and paired.extrapolate and paired.passes[0].stride == k
    assert paired.dt <= plain and (round(k) == 2 or 5e-4 / (round(k) - 2) > plain)
