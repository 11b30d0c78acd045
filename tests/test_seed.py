"""Abuodeh & Redmond's quarter-car verification case and the VBI-2D peer-code reference."""

import numpy as np
import pytest

import vbijax as vb


@pytest.fixture(scope="module")
def quarter_car_hht(qc_beam):
    return vb.simulate(qc_beam, vb.SprungMass(mass=1200.0, stiffness=5e5), speed=10.0, dt=1e-3)


def test_seed_dft_table(quarter_car_hht):
    res = quarter_car_hht
    f_v, a_v = vb.spectral_peak(np.asarray(res.vehicle_acceleration[:, 0]), 1e-3, n_fft=4096)
    f_b, a_b = vb.spectral_peak(np.asarray(res.bridge_acceleration(12.5)), 1e-3)
    assert a_v == pytest.approx(0.0113, rel=0.03) and abs(f_v - 2.20) <= 0.05
    assert a_b == pytest.approx(0.00880, rel=0.03) and abs(f_b - 1.99) <= 0.05


def test_quarter_car_matches_vbi2d(qc_beam, reference):
    res = vb.simulate(qc_beam, vb.SprungMass(mass=1200.0, stiffness=5e5), speed=10.0, dt=1e-3,
                      integrator=vb.Newmark(beta=0.25, gamma=0.5), n_modes=None)
    np.testing.assert_allclose(res.t, reference["t"], atol=1e-12)
    np.testing.assert_allclose(res.axle_position[:, 0], reference["x_front"], atol=1e-9)
    pairs = {
        "veh_body_acc": res.vehicle_acceleration[:, 0],
        "veh_body_disp": res.vehicle_displacement[:, 0],
        "bridge_mid_disp": res.bridge_displacement(12.5),
        "contact_force_down": res.contact_force[:, 0],
    }
    for name, got in pairs.items():
        ref = reference[name].ravel()
        err = np.max(np.abs(np.asarray(got) - ref)) / np.max(np.abs(ref))
        assert err < 1e-6, (name, err)
    np.testing.assert_allclose(np.asarray(qc_beam.natural_frequencies(20)), reference["beam_freqs_hz"], rtol=1e-8)
