"""Identification through the contact-point response (``inverse.Misfit(response="contact")``): its whitened
residual is unit white noise, it holds no suspension, and it locates a zone."""

import dataclasses

import jax
import numpy as np
import pytest

import inverse
import vbijax as vb

from conftest import SMALL_BEAM

CONTACT = inverse.Misfit("frequency", response="contact")
MODEL = inverse.ModelSettings(dt=2e-3)


def _passes(beam, vehicle, factors=None, speeds=(8.0, 12.0), noise=0.02, seed=3):
    keys = jax.random.split(jax.random.PRNGKey(seed), len(speeds))
    return [inverse.synthetic_measurement(beam, vehicle, s, 2e-3, factors=factors, noise=noise, key=k, channels=None,
                                          known_noise=True) for s, k in zip(speeds, keys)]


def test_the_whitened_contact_residual_of_noise_alone_is_unit_white(small_beam, hc_vehicle):
    # DOF noise of four very different levels, white: per interior bin the contact points' noise has covariance
    # H diag(σ²) Hᴴ, correlated between the axles (bounce and pitch drive both). Whitened, every row is N(0, 1)
    # and the two columns are uncorrelated: over N rows the mean square is 1 ± √(2/N), the correlation 0 ± 1/√N.
    data = _passes(small_beam, hc_vehicle, speeds=(10.0,))
    sig = np.array([0.01, 0.003, 0.05, 0.02])
    data = [dataclasses.replace(data[0], noise=sig)]
    problem = inverse.build_problem(small_beam, hc_vehicle, data, model=MODEL, misfit=CONTACT)
    info, transfer, whitening = problem.passes[0], problem.contact_transfer[0], problem.contact_whitening[0]
    rng = np.random.default_rng(0)
    rows = np.concatenate([np.asarray(problem.contact_block(sig * rng.standard_normal((info.n, 4)), info, whitening))
                           for _ in range(40)])
    n = rows.shape[0]
    np.testing.assert_allclose(np.mean(rows**2, axis=0), 1.0, atol=5 * np.sqrt(2.0 / n))
    assert abs(np.mean(rows[:, 0] * rows[:, 1])) < 5 / np.sqrt(n)
    # Not whitening the axles jointly would leave them correlated: the raw contact noise is far from independent.
    raw = np.einsum("bac,bc->ba", transfer[0] + 1j * transfer[1],
                    np.fft.rfft(sig * rng.standard_normal((info.n, 4)), axis=0)[1:transfer[0].shape[0] + 1])
    low = slice(0, raw.shape[0] // 20)  # below the axle-hop frequencies, where the body's noise dominates
    corr = np.abs(np.vdot(raw[low, 0], raw[low, 1])) / np.linalg.norm(raw[low, 0]) / np.linalg.norm(raw[low, 1])
    assert corr > 20 / np.sqrt(n)
    # The whitening follows the noise levels: doubling every σ halves C⁻¹H.
    doubled = problem.with_noise([2.0 * sig]).contact_whitening[0]
    np.testing.assert_allclose(doubled[0], 0.5 * whitening[0], rtol=1e-12, atol=1e-12 * np.abs(whitening[0]).max())


def test_the_contact_response_holds_no_suspension(small_beam, hc_vehicle):
    # Data from a car whose suspension is 30 % stiffer than the model's, on the model's own (damaged) bridge:
    # at the true damage the vehicle channels misfit by the suspension, the contact points far less (their
    # transfer function holds masses and tyres only; what remains comes through the tyre forces' effect on
    # the deck). Measured χ²/datum: ~10³ against ~10¹.
    le = small_beam.length / 12
    truth = vb.zone_factors(small_beam, start=5 * le, end=7 * le, loss=0.3)
    stiff = dataclasses.replace(hc_vehicle, front_suspension_stiffness=1.3 * hc_vehicle.front_suspension_stiffness,
                                rear_suspension_stiffness=1.3 * hc_vehicle.rear_suspension_stiffness)
    data = _passes(small_beam, stiff, factors=truth, speeds=(10.0,))
    at_truth = {"damage": 1.0 - np.asarray(truth)}
    chi2 = {}
    for name, misfit in (("vehicle", inverse.Misfit("frequency")), ("contact", CONTACT)):
        problem = inverse.build_problem(small_beam, hc_vehicle, data, model=MODEL, misfit=misfit)
        chi2[name] = float(np.mean(np.asarray(problem.residual_blocks(at_truth)[0]) ** 2))
    assert chi2["vehicle"] > 100.0
    assert chi2["contact"] < chi2["vehicle"] / 10.0, chi2


def test_the_contact_response_refuses_what_it_cannot_weigh(small_beam, hc_vehicle):
    with pytest.raises(ValueError, match="misfit: response 'contact' is compared per DFT bin"):
        inverse.Misfit(response="contact")
    with pytest.raises(ValueError, match="misfit: response must be 'vehicle' or 'contact', got 'axle'"):
        inverse.Misfit("frequency", response="axle")
    two = [inverse.synthetic_measurement(small_beam, hc_vehicle, 10.0, 2e-3, noise=0.0)]  # bounce and pitch only
    with pytest.raises(ValueError, match=r"measurements\[0\].channels: the contact-point response needs a record of "
                                         r"every DOF of the HalfCar"):
        inverse.build_problem(small_beam, hc_vehicle, two, model=MODEL, misfit=CONTACT)
    data = _passes(small_beam, hc_vehicle, speeds=(10.0,))
    with pytest.raises(ValueError, match="band: .* holds no DFT bin between 0 and the Nyquist frequency"):
        inverse.build_problem(small_beam, hc_vehicle, data, model=MODEL,
                              misfit=inverse.Misfit("frequency", band=(0.0, 1e-3), response="contact"))
    problem = inverse.build_problem(small_beam, hc_vehicle, data, model=MODEL, misfit=CONTACT)
    with pytest.raises(ValueError, match="discrepancy: the model discrepancy is estimated per recorded channel"):
        inverse.identify(small_beam, hc_vehicle, data, model=MODEL, misfit=CONTACT, progress=False)
    healthy = {"damage": np.zeros(12)}
    with pytest.raises(ValueError, match="rescale: the contact-point response is weighted by the DOFs' noise"):
        inverse.laplace(problem, healthy, rescale=(True,))
    assert problem.channel_names(problem.passes[0]) == ["contact_front_axle", "contact_rear_axle"]


@pytest.mark.slow
def test_identification_through_the_contact_points_finds_the_zone(hc_vehicle):
    # Data from a finer beam (24 elements) than the model (12), 2 % noise on every DOF, two passes: the
    # contact-point response alone locates a 30 % loss over elements 5–6 and fits to its noise.
    small = vb.Beam.uniform(n_elements=12, **SMALL_BEAM)
    fine = vb.Beam.uniform(n_elements=24, **SMALL_BEAM)
    le = small.length / 12
    data = _passes(fine, hc_vehicle, factors=vb.zone_factors(fine, start=5 * le, end=7 * le, loss=0.3))
    result = inverse.identify(small, hc_vehicle, data, model=MODEL, misfit=CONTACT, discrepancy=None,
                              optimiser=inverse.Optimiser(max_iter=80, n_starts=1), progress=False)
    zones = result.zones(threshold=0.1)
    assert len(zones) == 1
    start, end, loss = zones[0]
    assert 4 * le - 1e-9 <= start <= 6 * le + 1e-9 and 6 * le - 1e-9 <= end <= 8 * le + 1e-9
    assert loss == pytest.approx(0.3, abs=0.1)
    for chi2 in result.chi2_per_channel:  # N ≈ 1000 rows per column: the mean square of noise is 1 ± 0.045
        np.testing.assert_allclose(chi2, 1.0, atol=0.2)
    f, p = inverse.residual_spectra(result)[0]
    assert p.shape == (f.size, 2) and np.mean(p) == pytest.approx(np.mean(result.chi2_per_channel[0]), rel=1e-9)


@pytest.mark.slow
def test_the_contact_response_weighs_passes_in_lanes_on_a_deck(hc_vehicle):
    # A half car in each lane of a three-girder deck, every DOF recorded with 2 % noise: at the true damage of
    # girder 0 the whitened contact residual is the noise (χ²/datum 1 within the model's own small error, the
    # data having every mode), at the healthy deck it is not.
    from test_deck_identify import _deck

    deck = _deck()
    car = dataclasses.replace(hc_vehicle, front_distance=2.0, rear_distance=2.0)
    truth = np.asarray(deck.zone_factors(girder=0, start=4.0, end=8.0, loss=0.3))
    data = [inverse.synthetic_measurement(deck, car, 10.0, 2e-3, factors=truth, channels=None, noise=0.02,
                                          key=jax.random.PRNGKey(i), known_noise=True, lane_offset=lane)
            for i, lane in enumerate((0.75, -0.75))]
    problem = inverse.build_problem(deck, car, data, model=MODEL, misfit=CONTACT)
    girder_loss = 1.0 - truth[:18]  # the damage field's 3 × 6 girder elements (transverse members last)

    def chi2(loss):
        return [np.mean(np.asarray(b) ** 2, axis=0) for b in problem.residual_blocks({"damage": loss})]

    at_truth, healthy = chi2(girder_loss), chi2(np.zeros_like(girder_loss))
    for fit, off in zip(at_truth, healthy):  # measured: 0.88–1.13 at the truth, 5.6–63 healthy
        np.testing.assert_allclose(fit, 1.0, atol=0.25)
        assert np.all(off > 3.0)
