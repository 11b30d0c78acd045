"""Several vehicles, approach lengths, acceleration, run length."""

import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb


@pytest.mark.slow
def test_default_run_ends_when_last_axle_leaves(hc_beam, hc_vehicle):
    res = vb.simulate(hc_beam, hc_vehicle, speed=10.0, dt=1e-3)
    # (21.3 m + 6 m wheelbase) / 10 m/s = 2.73 s: 2731 samples.
    assert res.t.shape == (2731,)
    np.testing.assert_allclose(res.axle_position[-1], [27.3, 21.3], atol=1e-9)
    assert res.vehicle_acceleration.shape == (2731, 4)
    assert res.contact_force.shape == (2731, 2)
    assert res.dof_names == ("bounce", "pitch", "front_axle", "rear_axle")


@pytest.mark.slow
def test_moving_forces_superpose(qc_beam):
    a = vb.MovingVehicle(vb.MovingForce(1e5), speed=10.0)
    b = vb.MovingVehicle(vb.MovingForce(5e4), speed=15.0, start=-5.0)
    both = vb.simulate(qc_beam, [a, b], duration=2.0)
    ra = vb.simulate(qc_beam, [a], duration=2.0)
    rb = vb.simulate(qc_beam, [b], duration=2.0)
    np.testing.assert_allclose(both.bridge_displacement(12.5), ra.bridge_displacement(12.5)
                               + rb.bridge_displacement(12.5), rtol=1e-10, atol=1e-15)


def test_constant_acceleration_kinematics(qc_beam):
    res = vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), speed=5.0, acceleration=2.0, approach_length=3.0)
    t = np.asarray(res.t)
    np.testing.assert_allclose(res.axle_position[:, 0], -3.0 + 5.0 * t + t**2, atol=1e-9)
    # Ends when the axle reaches x = L: 28 = 5t + t².
    assert t[-1] == pytest.approx((-5 + np.sqrt(25 + 4 * 28)) / 2, abs=1e-3)


@pytest.mark.slow
def test_vehicle_on_approach_does_not_load_the_bridge(qc_beam):
    res = vb.simulate(qc_beam, vb.QuarterCar(body_mass=1000.0, axle_mass=100.0, suspension_stiffness=4e4,
                                              tyre_stiffness=4e5), speed=10.0, approach_length=5.0)
    off = np.asarray(res.axle_position[:, 0]) < 0
    assert np.all(np.asarray(res.bridge_displacement(12.5))[off] == 0.0)
    np.testing.assert_allclose(np.asarray(res.contact_force[off, 0]), float(res.static_load[0]), rtol=1e-12)


@pytest.mark.slow
def test_truck_on_continuous_beam(hc_vehicle):
    from test_vehicle import three_axle_truck

    beam = vb.Beam.uniform(40.0, 3e10, 2.0, 9000.0, 40, damping_ratio=0.02,
                           supports=[("pinned", 0.0), ("roller", 20.0), ("roller", "end")])
    res = vb.simulate(beam, three_axle_truck(), speed=15.0, dt=2e-3)
    assert bool(res.finite)
    assert res.contact_force.shape[1] == 3
    # Over the interior support the deflection stays zero.
    np.testing.assert_allclose(res.bridge_displacement(20.0), 0.0, atol=1e-14)
    assert float(jnp.min(res.bridge_displacement(10.0))) < 0
