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


@pytest.mark.slow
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


def test_the_transfer_function_of_a_quarter_car_is_its_closed_form():
    # Quarter car: the tyre carries the whole car, P − P_s = m_s a_s + m_u a_u, and ü_c = a_u + P̈/(k_t + c_t d/dt),
    # so H(ω) = [−ω² m_s, k_t + iω c_t − ω² m_u] / (k_t + iω c_t) for the DOFs (body, axle).
    car = vb.QuarterCar(**QUARTER)
    f = np.array([0.0, 0.5, 3.0, 12.0, 80.0])
    w = 2 * np.pi * f
    z = QUARTER["tyre_stiffness"] + 1j * w * QUARTER["tyre_damping"]
    truth = np.stack([-(w**2) * QUARTER["body_mass"], z - w**2 * QUARTER["axle_mass"]], axis=1) / z[:, None]
    got = np.asarray(vb.contact_point_transfer(car, f))
    assert got.shape == (5, 1, 2)
    np.testing.assert_allclose(got[:, 0, :], truth, rtol=0, atol=64 * EPS * np.abs(truth).max())


@pytest.mark.parametrize("vehicle", [vb.HalfCar(**HC_VEHICLE), vb.QuarterCar(**QUARTER)], ids=["half", "quarter"])
def test_the_time_domain_recovery_realises_the_transfer_function_to_second_order(vehicle):
    # A harmonic of every DOF at f: past the start the recovered contact acceleration is Re(H(ω) e^{iωt}) up to the
    # second differences' and the trapezoid's O((ω dt)²), so halving dt divides the error by 4.
    f, n_dof = 7.0, len(vehicle.dof_names)
    phase = np.linspace(0.0, 2.0, n_dof)
    h = np.asarray(vb.contact_point_transfer(vehicle, np.array([f])))[0]  # (n_axles, n_dof)
    errors = []
    for dt in (1e-3, 5e-4):
        t = np.arange(0.0, 1.0, dt)
        wave = np.exp(1j * (2 * np.pi * f * t[:, None] + phase[None, :]))  # (n_t, n_dof)
        got = np.asarray(vb.contact_point_acceleration(vehicle, wave.real, dt))
        truth = (wave @ h.T).real
        inside = (t > 0.3) & (t < 0.95)  # past 50 tyre time constants, away from the one-sided end formula
        errors.append(np.abs(got - truth)[inside].max() / np.abs(truth).max())
    order = np.log2(errors[0] / errors[1])
    assert 1.9 < order < 2.1, (errors, order)  # 2.000 measured: the next term is O((ω dt)⁴)


def test_the_transfer_function_refuses_bad_frequencies_and_full_cars():
    with pytest.raises(ValueError, match="frequency: must be a 1-D array of finite frequencies >= 0"):
        vb.contact_point_transfer(vb.HalfCar(**HC_VEHICLE), np.array([-1.0, 2.0]))
    with pytest.raises(ValueError, match="its 4 tyres carry 3 rigid-body motions"):
        vb.contact_point_transfer(vb.FullCar(**FULL), np.array([1.0]))
