"""inverse._diagnostics: an identification says when the data contradict its model, or it did not finish."""

import types

import jax
import numpy as np
import pytest

import inverse
import vbijax as vb
from inverse import _optimise
from inverse._diagnostics import CHI2_LIMIT, diagnose
from inverse._loss import PassInfo

from conftest import HC_VEHICLE

SMALL_BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)


def _problem():
    ns = types.SimpleNamespace(passes=(PassInfo(10.0, 0, (0, 1), 100, 3.0), PassInfo(12.0, 0, (0, 2), 100, 2.5)),
                               vehicles=(vb.HalfCar(**HC_VEHICLE),), discrepancy=None, misfit=inverse.Misfit())
    ns.channel_names = lambda info: inverse.Problem.channel_names(ns, info)
    return ns


def test_each_finding_is_named():
    chi2 = (np.array([1.1, 4.2]), np.array([0.9, 1.0]))
    found = diagnose(_problem(), chi2, np.array([1.0, 0.7, 0.0501]), 0.05,
                     {"fit": (False, 150, 150), "refit": (True, 12, 150), "calibration": (False, 40, 150)})
    assert len(found) == 4
    assert found[0].startswith(f"χ²/datum 4.2 > {CHI2_LIMIT:g} on pass 0 (10 m/s) pitch")
    assert "the fit stage stopped at its iteration cap (150)" in found[1]
    assert "the calibration stage stopped after 40 iterations" in found[2]
    assert "element(s) [2] sits at its lower bound 0.05" in found[3]


def test_a_good_fit_has_no_findings():
    assert diagnose(_problem(), (np.ones(2), np.full(2, 2.9)), np.ones(3), 0.05, {"fit": (True, 20, 150)}) == []


@pytest.mark.slow
def test_a_rough_road_the_model_does_not_know_is_reported_not_silently_fitted(monkeypatch):
    # Data under a class A road with a 0.01 m/s² sensor floor, identified with the road taken as smooth:
    # the model cannot fit the road-excited response, and the answer must say so.
    beam = vb.Beam.uniform(n_elements=8, **SMALL_BEAM)
    car = vb.HalfCar(**HC_VEHICLE)
    road = vb.iso8608(jax.random.PRNGKey(5), "A", length=40.0, start=-8.0)
    m = inverse.synthetic_measurement(beam, car, 15.0, 2e-3, road=road, noise=0.0, n_modes=8)
    noisy = inverse.Measurement(m.speed, m.dt, m.vehicle_acceleration + 0.01 * np.asarray(
        jax.random.normal(jax.random.PRNGKey(6), m.vehicle_acceleration.shape)), m.channels, noise=[0.01, 0.003])
    # The model discrepancy (the default) takes the road-excited misfit into the likelihood, and the
    # answer names it: the channel, its χ² against the noise alone and the discrepancy's level. (Without
    # it, discrepancy=None, the χ² warning of test_each_finding_is_named is what reports the misfit.)
    compiled = _optimise._step._cache_size()
    # The records' own check (a noise level estimated from a band that is not white: test_measurement) is
    # issued and kept with the fit's findings; here it reports what identify gave it.
    monkeypatch.setattr(inverse._identify, "noise_estimate_warnings", lambda ms: [f"checked {len(ms)} record(s)"])
    with pytest.warns(inverse.IdentificationWarning, match=r"checked 1 record\(s\)"), \
            pytest.warns(inverse.IdentificationWarning, match=r"model error on bounce: χ²/datum against the noise"):
        result = inverse.identify(beam, car, [noisy], model=inverse.ModelSettings(dt=2e-3, n_modes=8),
                                  optimiser=inverse.Optimiser(max_iter=5, n_starts=1), refit=False, level=None,
                                  progress=False)
    assert result.discrepancy is not None and result.discrepancy.rms("bounce") > 0.01
    assert result.warnings[-1] == "checked 1 record(s)"
    # The problem carried the discrepancy's leaves (zero) from the fit on: the discrepancy stage changed
    # their values, not the problem's structure, and ran the fit's compiled step.
    assert _optimise._step._cache_size() - compiled <= 1
    assert result.chi2_per_datum[0] == pytest.approx(float(np.mean(result.chi2_per_channel[0])))
    assert max(result.chi2_noise_per_channel[0]) > CHI2_LIMIT and max(result.chi2_per_channel[0]) < 1.5
