"""Moving force (Frýba) and sprung mass (Yang, Lin & Yau 2004) closed forms."""

import numpy as np
import pytest

import vbijax as vb
from closed_form import fryba_deflection, yang_sprung_mass_acceleration


@pytest.mark.slow
def test_moving_force_midspan_deflection_matches_fryba(qc_beam):
    P, v = 1.0e5, 10.0
    res = vb.simulate(qc_beam, vb.MovingForce(P), speed=v, dt=1e-3, integrator=vb.Newmark())
    t = np.asarray(res.t)
    ref = fryba_deflection(12.5, t, length=25.0, EI=2.75e10 * 0.12, m=4800.0, force=P, speed=v)
    got = np.asarray(res.bridge_displacement(12.5))
    assert np.max(np.abs(got - ref)) < 0.005 * np.max(np.abs(ref))


def test_sprung_mass_matches_yang_closed_form(qc_beam):
    # The closed form keeps mode 1 only and neglects the vehicle inertia in the
    # bridge: compare with a one-mode model and a mass ratio of 1e-5, where the
    # neglected interaction is O(1e-5) and the time-discretisation phase error
    # (ω_v Δt)²/12 per radian is ~3e-5.
    mass, k = 1.2, 500.0
    res = vb.simulate(qc_beam, vb.SprungMass(mass, k), speed=10.0, dt=1e-3, integrator=vb.Newmark(), n_modes=1,
                      static_correction=False)
    t = np.asarray(res.t)
    ref = yang_sprung_mass_acceleration(t, length=25.0, EI=2.75e10 * 0.12, m_beam=4800.0, mass=mass, stiffness=k,
                                        speed=10.0)
    got = np.asarray(res.vehicle_acceleration[:, 0])
    assert np.max(np.abs(got - ref)) < 0.01 * np.max(np.abs(ref))


def test_full_model_close_to_yang_for_seed_vehicle(qc_beam):
    # With all modes and Abuodeh & Redmond's 1 % mass ratio the closed form is an
    # approximation; its dominant spectral line must still agree.
    res = vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), speed=10.0, dt=1e-3, integrator=vb.Newmark())
    t = np.asarray(res.t)
    ref = yang_sprung_mass_acceleration(t, length=25.0, EI=2.75e10 * 0.12, m_beam=4800.0, mass=1200.0,
                                        stiffness=5e5, speed=10.0)
    fr, ar = vb.spectral_peak(ref, 1e-3, 4096)
    fg, ag = vb.spectral_peak(np.asarray(res.vehicle_acceleration[:, 0]), 1e-3, 4096)
    assert abs(fr - fg) < 0.25
    assert abs(ag - ar) < 0.1 * ar
