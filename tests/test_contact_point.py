"""The contact-point response: tyre forces and the contact points' acceleration from a vehicle's accelerations,
against the simulated tyre forces (an identity of the equations of motion) and a closed form on rigid ground."""

import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from conftest import HC_BEAM, HC_VEHICLE

EPS = np.finfo(float).eps
QUARTER = dict(body_mass=3000.0, axle_mass=400.0, suspension_stiffness=3.0e5, suspension_damping=8.0e3,
               tyre_stiffness=1.5e6, tyre_damping=3.0e3)
A, WAVELENGTH, SPEED = 0.002, 5.0, 10.0
FULL = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
            rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
            front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0, rear_distance=3.0,
            track_width=2.0)


@pytest.fixture(scope="module")
def beam():
    return vb.Beam.uniform(**HC_BEAM)


@pytest.fixture(scope="module")
def road():
    # A sine on a 1 mm grid: the model's piecewise-linear profile is the sine to (2π·1 mm/λ)²/8 ≈ 2e-7.
    x = np.arange(-40.0, 40.0, 0.001)
    return vb.Profile(x, A * np.sin(2 * np.pi * x / WAVELENGTH))


def test_tyre_forces_are_the_vehicles_force_balance(beam, road):
    car = vb.HalfCar(**HC_VEHICLE)
    r = vb.simulate(beam, car, speed=SPEED, dt=1e-3, road=road, approach_length=8.0)
    # Equilibrium accelerations satisfy the equations of motion at every output time, so their
    # rigid-body projection gives the run's own tyre forces to round-off.
    dynamic = np.asarray(r.contact_force - r.static_load)
    got = np.asarray(vb.tyre_forces(car, r.vehicle_acceleration))
    np.testing.assert_allclose(got, dynamic, rtol=0, atol=100 * EPS * np.abs(np.asarray(r.contact_force)).max())


@pytest.mark.parametrize("vehicle", [vb.HalfCar(**HC_VEHICLE), vb.QuarterCar(**QUARTER)], ids=["half", "quarter"])
def test_on_rigid_ground_the_contact_points_move_with_the_road_to_second_order(beam, road, vehicle):
    # Before the bridge the contact point is the road itself: ü_c = v² r''(x) in closed form. The recovery
    # differentiates the discrete run twice, so it converges at second order in dt (the quarter car's tyre
    # damper through the trapezoidal rule, also second order).
    errors = []
    for dt in (2e-3, 1e-3):
        r = vb.simulate(beam, vehicle, speed=SPEED, dt=dt, road=road, approach_length=30.0, duration=2.0)
        got = np.asarray(vb.contact_point_acceleration(vehicle, r.vehicle_acceleration, dt))
        x = np.asarray(r.axle_position)
        k = 2 * np.pi / WAVELENGTH
        truth = -A * (k * SPEED) ** 2 * np.sin(k * x)
        assert np.all(x < 0.0)
        later = np.asarray(r.t) > 0.1  # past the start: 50 of the quarter car's tyre time constants c_t/k_t
        errors.append(np.abs(got - truth)[later][:-4].max() / (A * (k * SPEED) ** 2))
    order = np.log2(errors[0] / errors[1])
    assert 1.7 < order < 2.3, (errors, order)
    assert errors[-1] < 1e-2  # 5.7e-3 (half car) and 1.4e-3 (quarter car) measured at 1 ms


def test_the_contact_point_response_runs_inside_a_callers_jit(beam, road):
    import jax

    car = vb.HalfCar(**HC_VEHICLE)
    a = vb.simulate(beam, car, speed=SPEED, dt=1e-3, road=road, approach_length=8.0).vehicle_acceleration
    eager = np.asarray(vb.contact_point_acceleration(car, a, 1e-3))
    # The vehicle's matrices are numbers inside the jit too (its fields are): the same function, compiled.
    jitted = np.asarray(jax.jit(lambda acc: vb.contact_point_acceleration(car, acc, 1e-3))(a))
    np.testing.assert_allclose(jitted, eager, rtol=0, atol=64 * EPS * np.abs(eager).max())


def test_a_vehicle_whose_tyre_forces_the_accelerations_do_not_fix_is_refused():
    car = vb.FullCar(**FULL)
    with pytest.raises(ValueError, match="its 4 tyres carry 3 rigid-body motions"):
        vb.tyre_forces(car, jnp.zeros((10, 7)))
    half = vb.HalfCar(**HC_VEHICLE)
    with pytest.raises(ValueError, match=r"acceleration: must be \(n_t, 4\), every DOF of the HalfCar"):
        vb.tyre_forces(half, jnp.zeros((10, 2)))
    with pytest.raises(ValueError, match="dt"):
        vb.contact_point_acceleration(half, jnp.zeros((10, 4)), 0.0)
    with pytest.raises(ValueError, match="at least 4 samples"):
        vb.contact_point_acceleration(half, jnp.zeros((3, 4)), 1e-3)
    with pytest.raises(ValueError, match="vehicle: must be a vbijax vehicle, got object"):
        vb.tyre_forces(object(), jnp.zeros((10, 4)))
