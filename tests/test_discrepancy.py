"""inverse._discrepancy: the model-discrepancy level, estimated from residual spectra, and its likelihood."""

import dataclasses

import jax
import numpy as np
import pytest

import inverse
import vbijax as vb
from inverse._discrepancy import coefficient_frequencies, estimate_level

from conftest import HC_VEHICLE

SPECTRAL = inverse.Misfit("frequency")


def _coefficients(n, dt, sigma, psd_of_f, key):
    """Orthonormal DFT coefficients of white noise σ plus a process whose one-sided PSD is ``psd_of_f``."""
    f = coefficient_frequencies(SPECTRAL, n, dt)
    var = sigma**2 + psd_of_f(f) * 0.5 / dt
    return f, np.sqrt(var) * np.asarray(jax.random.normal(key, f.shape))


def test_white_noise_alone_sets_no_level():
    # 4σ significance per band: over 12 bands a false level has probability ~1e-4; this key has none.
    names, res, sig, freqs, rates = [], [], [], [], []
    for i, (n, dt) in enumerate([(2731, 1e-3), (1366, 2e-3), (4001, 5e-4)]):
        f, c = _coefficients(n, dt, 0.01, lambda f: 0.0 * f, jax.random.PRNGKey(i))
        names.append(["bounce"]), res.append(c[:, None]), sig.append(np.array([0.01])), freqs.append(f)
        rates.append(1 / dt)
    level = estimate_level(names, res, sig, freqs, rates, inverse.Discrepancy())
    assert not level.active and level.rms("bounce") == 0.0


def test_a_band_limited_discrepancy_is_recovered_across_rates():
    # A PSD of 4e-5 (m/s²)²/Hz over 10–40 Hz, three passes at 2 kHz, 1 kHz and 500 Hz with one noise floor:
    # pooled by PSD (not by per-sample variance), each band's estimate has relative standard error
    # √(2/N)·(1 + σ²/(D f_s/2)); the bands inside 10–40 Hz hold it within 5 of those, the rest hold none.
    d0, band = 4e-5, (10.0, 40.0)

    def psd(f):
        return np.where((f >= band[0]) & (f < band[1]), d0, 0.0)

    names, res, sig, freqs, rates = [], [], [], [], []
    for i, dt in enumerate([5e-4, 1e-3, 2e-3]):
        n = int(round(2.7 / dt))
        f, c = _coefficients(n, dt, 0.01, psd, jax.random.PRNGKey(10 + i))
        names.append(["pitch"]), res.append(c[:, None]), sig.append(np.array([0.01])), freqs.append(f)
        rates.append(1 / dt)
    level = estimate_level(names, res, sig, freqs, rates, inverse.Discrepancy(n_bands=12))
    edges = np.asarray(level.edges[0])
    inside = (edges[:-1] >= band[0]) & (edges[1:] <= band[1])
    outside = (edges[1:] <= band[0]) | (edges[:-1] >= band[1])
    assert inside.any() and outside.any()
    est = np.asarray(level.psd[0])
    for b in np.flatnonzero(inside):
        count = sum(int(np.sum((f >= edges[b]) & (f < edges[b + 1]))) for f in freqs)
        rel = np.sqrt(2.0 / count) * (1 + 0.01**2 / (d0 * 0.5 / 2e-3))  # the 500 Hz pass: the least signal per noise
        assert est[b] == pytest.approx(d0, rel=5 * rel)
    assert np.all(est[outside] == 0.0)
    # Its RMS over the band: √(D·Δf).
    assert level.rms("pitch") == pytest.approx(np.sqrt(d0 * 30.0), rel=0.35)


def test_settings_are_checked_by_name():
    with pytest.raises(ValueError, match="Discrepancy.n_bands"):
        inverse.Discrepancy(n_bands=0)
    with pytest.raises(ValueError, match="Discrepancy.significance"):
        inverse.Discrepancy(significance=-1.0)
    with pytest.raises(ValueError, match="Discrepancy.rounds"):
        inverse.Discrepancy(rounds=0)


def _small_problem(misfit=None):
    beam = vb.Beam.uniform(n_elements=6, length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0,
                           damping_ratio=0.03)
    car = vb.HalfCar(**HC_VEHICLE)
    m = inverse.synthetic_measurement(beam, car, 20.0, 4e-3, noise=0.05, key=jax.random.PRNGKey(3), n_modes=6)
    return inverse.build_problem(beam, car, [m], model=inverse.ModelSettings(dt=4e-3, n_modes=6), misfit=misfit)


@pytest.mark.slow
@pytest.mark.parametrize("band", [None, (0.0, 20.0)])
def test_a_zero_level_leaves_the_likelihood_as_it_was(band):
    # With D = 0 the spectral whitening is the noise's: the same χ² (by Parseval over the full band, and
    # identically over a band of the frequency-domain misfit) to round-off.
    problem = _small_problem(None if band is None else inverse.Misfit("frequency", band))
    nat = {"damage": np.zeros(problem.basis.n_basis)}  # the truth: the healthy bridge of the data
    zero = inverse.estimate_discrepancy(problem, nat)
    assert not zero.active
    with_zero = dataclasses.replace(problem, discrepancy=zero)
    a = float(inverse.objective(problem, problem.free_from_natural(nat)))
    b = float(inverse.objective(with_zero, with_zero.free_from_natural(nat)))
    assert b == pytest.approx(a, rel=1e-12)


def test_a_level_whitens_by_noise_and_discrepancy_together():
    # Every coefficient of a band with level D is divided by √(σ² + D·f_s/2): the χ² of those rows falls by
    # exactly that factor, and rows of a band without a level keep theirs.
    problem = _small_problem()
    nat = problem.natural_from_free({"damage": problem.basis.initial(0.05)})
    estimate = inverse.estimate_discrepancy(problem, nat)
    zero = dataclasses.replace(estimate, psd=tuple(np.zeros_like(np.asarray(p)) for p in estimate.psd))
    psd = [np.zeros_like(np.asarray(p)) for p in zero.psd]
    psd[0][-1] = 1e-4  # the top band of the first channel
    level = dataclasses.replace(zero, psd=tuple(psd))
    base = np.asarray(dataclasses.replace(problem, discrepancy=zero).residual_blocks(nat)[0])
    weighted = np.asarray(dataclasses.replace(problem, discrepancy=level).residual_blocks(nat)[0])
    info = problem.passes[0]
    f = coefficient_frequencies(SPECTRAL, info.n, problem.dt)
    top = level.band_of(level.channels[0], f) == len(psd[0]) - 1
    sigma = float(problem.sigmas[0][0])
    factor = 1.0 / np.sqrt(1.0 + 1e-4 * 0.5 / problem.dt / sigma**2)
    np.testing.assert_allclose(weighted[top, 0], base[top, 0] * factor, rtol=1e-12)
    np.testing.assert_array_equal(weighted[~top, 0], base[~top, 0])
    np.testing.assert_array_equal(weighted[:, 1], base[:, 1])


def test_the_estimated_discrepancy_is_kept_in_the_identification_file(tmp_path, small_problem):
    from conftest import identification_at

    level = inverse.DiscrepancyLevel(("bounce", "pitch"), ((0.0, 5.0, 125.0), (0.0, 125.0)),
                                     (np.array([2e-4, 0.0]), np.array([3e-6])))
    ident = dataclasses.replace(identification_at(small_problem), discrepancy=level)
    path = inverse.save_identification(tmp_path / "id.npz", ident)
    back = inverse.load_identification(path).discrepancy
    assert back.channels == level.channels and back.edges == level.edges
    for a, b in zip(back.psd, level.psd):
        np.testing.assert_array_equal(a, b)  # JSON keeps a float64 exactly (shortest repr)
    assert back.rms("bounce") == level.rms("bounce") and back.strongest_band("pitch") == (0.0, 125.0)
    plain = inverse.save_identification(tmp_path / "none.npz", identification_at(small_problem))
    assert inverse.load_identification(plain).discrepancy is None
    # A file whose discrepancy does not fit its bands is refused by name.
    meta, arrays = vb.load_archive(path, {"vbijax.identification": 1})
    meta["discrepancy"]["psd"][0] = [2e-4]
    bad = vb.save_archive(tmp_path / "bad.npz", "vbijax.identification", arrays,
                          {k: v for k, v in meta.items() if k not in ("format", "format_version", "created",
                                                                      "versions")})
    with pytest.raises(vb.ResultFileError, match="metadata.discrepancy: channel 'bounce'"):
        inverse.load_identification(bad)


@pytest.mark.slow
def test_a_discrepancy_confined_to_one_band_is_found_though_the_overall_chi2_fits_the_noise():
    # A 60 Hz tone of amplitude A = 0.7σ on bounce, beside white noise σ known on both channels: over the
    # record's N data it raises χ²/datum by A²/(4σ²) = 0.12, within 4 standard deviations (4·√(2/N) = 0.22)
    # of a noise-only fit, but in the band that holds it by n·A²/(2σ²) over the band's coefficients, many
    # times its 4σ bound. The stage estimates a level there, and only there.
    beam = vb.Beam.uniform(n_elements=6, length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0,
                           damping_ratio=0.03)
    car = vb.HalfCar(**HC_VEHICLE)
    dt, sigma, tone = 4e-3, np.array([0.01, 0.003]), 60.0
    clean = inverse.synthetic_measurement(beam, car, 20.0, dt, noise=0.0, n_modes=6)
    t = np.asarray(clean.t)
    rng = np.random.default_rng(5)
    acc = np.asarray(clean.vehicle_acceleration) + sigma * rng.standard_normal((t.size, 2))
    acc[:, 0] += 0.7 * sigma[0] * np.sin(2.0 * np.pi * tone * t)
    record = inverse.Measurement(20.0, dt, acc, clean.channels, sigma)
    problem = inverse.with_discrepancy(inverse.build_problem(
        beam, car, [record], model=inverse.ModelSettings(dt=dt, n_modes=6)))
    result = inverse.fit(problem, inverse.Optimiser(max_iter=20, n_starts=1), progress=False)
    nat = problem.natural_from_free(result.free)
    n_data = acc.size
    chi2 = 2.0 * (result.value - float(problem.penalty(nat))) / n_data
    assert chi2 < 1.0 + 4.0 * np.sqrt(2.0 / n_data)  # the overall χ² alone would call this a fit to the noise
    problem, _ = inverse.fit_discrepancy(problem, result, progress=False)
    level = problem.discrepancy
    assert level.active and level.rms("pitch") == 0.0
    low, high = level.strongest_band("bounce")
    assert low <= tone < high
