"""vbijax against the hand-coded NumPy peer-style solver (benchmarks/numpy_reference.py).

The NumPy code assembles the full coupled FE system (beam physical DOFs +
half-car DOFs, tyre coupling rebuilt in K(t), C(t) every step) and solves it
densely; vbijax integrates the bridge in modal coordinates with a per-step
2 × 2 contact solve. Same physics and the same HHT-α scheme, so they agree to
round-off (accelerations compared as the HHT variable, which the NumPy code
reports).
"""

import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import vbijax as vb

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from numpy_reference import BEAM, HALF_CAR, simulate_numpy

# One worker runs this file: its module fixture (the NumPy solver's 800 dense steps) is computed once.
pytestmark = pytest.mark.xdist_group("numpy_reference")

DURATION = 0.8  # s: the front axle enters at 0 s, the rear axle at 0.6 s; both on the damaged span after


def _rel(got, ref):
    got, ref = np.asarray(got), np.asarray(ref)
    return float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))


@pytest.fixture(scope="module")
def both():
    beam = vb.Beam.uniform(**BEAM)
    veh = vb.HalfCar(**HALF_CAR)
    f = vb.zone_factors(beam, 10.0, 12.5, 0.3)
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=36.0, start=-7.0)
    res = vb.simulate(beam.with_stiffness_factors(f), veh, speed=10.0, dt=1e-3, road=road,
                      integrator=vb.HHT(alpha=-0.41421), duration=DURATION,
                      saveat=vb.SaveAt(acceleration="algorithmic"), n_modes=None)
    n_steps = res.t.shape[0] - 1
    ref = simulate_numpy(np.asarray(f), 10.0, 1e-3, np.asarray(road.x), np.asarray(road.elevation),
                         alpha=-0.41421, n_steps=n_steps)
    return res, ref


@pytest.mark.slow
def test_time_grid(both):
    res, ref = both
    assert ref["t"].shape == (801,)
    np.testing.assert_allclose(ref["t"], np.asarray(res.t), rtol=0, atol=1e-15)


@pytest.mark.slow
def test_vehicle_acceleration_matches(both):
    res, ref = both
    assert ref["vehicle_acceleration"].shape == (801, 4)
    for k in range(4):
        err = _rel(ref["vehicle_acceleration"][:, k], res.vehicle_acceleration[:, k])
        assert err < 1e-6, (res.dof_names[k], err)


def test_contact_force_matches(both):
    res, ref = both
    assert ref["contact_force"].shape == (801, 2)
    for k in range(2):
        assert _rel(ref["contact_force"][:, k], res.contact_force[:, k]) < 1e-6, k


def test_midspan_displacement_matches(both):
    res, ref = both
    mid = np.asarray(res.bridge_displacement(BEAM["length"] / 2))
    assert np.max(np.abs(mid)) > 1e-4  # the half car is on the span: a real deflection to compare
    assert _rel(ref["midspan_displacement"], mid) < 1e-6
