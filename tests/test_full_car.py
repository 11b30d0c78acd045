"""The full car (7 DOFs): statics, modes against its symmetric and antisymmetric halves, and runs on a beam."""

import jax
import numpy as np
import pytest
from conftest import HC_BEAM, HC_VEHICLE

import vbijax as vb

FULL = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
            rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
            front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0, rear_distance=3.0,
            track_width=2.0, front_suspension_damping=5000.0, rear_suspension_damping=8000.0)


def _equivalent_half_car(c):
    """The half car a symmetric full car's in-phase motion is: two wheels of an axle as one."""
    return vb.HalfCar(body_mass=c["body_mass"], pitch_inertia=c["pitch_inertia"],
                      front_axle_mass=2 * c["front_axle_mass"], rear_axle_mass=2 * c["rear_axle_mass"],
                      front_suspension_stiffness=2 * c["front_suspension_stiffness"],
                      rear_suspension_stiffness=2 * c["rear_suspension_stiffness"],
                      front_tyre_stiffness=2 * c["front_tyre_stiffness"],
                      rear_tyre_stiffness=2 * c["rear_tyre_stiffness"], front_distance=c["front_distance"],
                      rear_distance=c["rear_distance"],
                      front_suspension_damping=2 * c["front_suspension_damping"],
                      rear_suspension_damping=2 * c["rear_suspension_damping"])


def test_static_wheel_loads():
    car, g = vb.FullCar(**FULL), 9.81
    a, b, m = FULL["front_distance"], FULL["rear_distance"], FULL["body_mass"]
    front = m * g * b / (2 * (a + b)) + FULL["front_axle_mass"] * g
    rear = m * g * a / (2 * (a + b)) + FULL["rear_axle_mass"] * g
    np.testing.assert_allclose(car.static_axle_loads(g), [front, front, rear, rear], rtol=1e-12)
    np.testing.assert_allclose(car.lateral(), [1.0, -1.0, 1.0, -1.0])
    assert car.offsets() == (0.0, 0.0, 6.0, 6.0)


def test_modes_are_those_of_the_in_phase_half_car_and_the_roll_system():
    c = FULL
    h, kf, kr = c["track_width"] / 2, c["front_suspension_stiffness"], c["rear_suspension_stiffness"]
    # Antisymmetric motion: roll θ with the left wheels at +u and the right ones at −u per axle.
    mass = np.diag([c["roll_inertia"], 2 * c["front_axle_mass"], 2 * c["rear_axle_mass"]])
    stiff = np.zeros((3, 3))
    for j, k in ((1, kf), (2, kr)):
        e = np.zeros(3)
        e[0], e[j] = h, -1.0
        stiff += 2 * k * np.outer(e, e)
    stiff += np.diag([0.0, 2 * c["front_tyre_stiffness"], 2 * c["rear_tyre_stiffness"]])
    roll = np.sqrt(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real) / (2 * np.pi)
    expected = np.sort(np.r_[np.asarray(_equivalent_half_car(c).natural_frequencies()), roll])
    np.testing.assert_allclose(vb.FullCar(**c).natural_frequencies(), expected, rtol=1e-10)


@pytest.mark.slow
def test_a_symmetric_full_car_on_a_beam_is_its_half_car_and_does_not_roll():
    beam = vb.Beam.uniform(**HC_BEAM)
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=36.0, start=-7.0)
    full = vb.simulate(beam, vb.FullCar(**FULL), speed=12.0, dt=2e-3, road=road)
    half = vb.simulate(beam, _equivalent_half_car(FULL), speed=12.0, dt=2e-3, road=road)
    acc_full, acc_half = np.asarray(full.vehicle_acceleration), np.asarray(half.vehicle_acceleration)
    # Two programs of the same equations: agreement to the model's round-off (~1e-9 of the peak).
    for j_full, j_half in ((0, 0), (1, 1), (3, 2), (4, 2), (5, 3), (6, 3)):
        scale = np.abs(acc_half[:, j_half]).max()
        np.testing.assert_allclose(acc_full[:, j_full], acc_half[:, j_half], atol=1e-8 * scale)
    assert np.abs(acc_full[:, 2]).max() <= 1e-8 * np.abs(acc_full[:, 1]).max()
    p_full, p_half = np.asarray(full.contact_force), np.asarray(half.contact_force)
    np.testing.assert_allclose(p_full[:, 0] + p_full[:, 1], p_half[:, 0], rtol=1e-9)
    np.testing.assert_allclose(p_full[:, 2] + p_full[:, 3], p_half[:, 1], rtol=1e-9)


def test_bad_full_car_names_the_field():
    with pytest.raises(ValueError, match="track_width: must be finite and > 0"):
        vb.FullCar(**{**FULL, "track_width": -1.0})
    with pytest.raises(ValueError, match="LinearVehicle.lateral_offsets: must have shape"):
        lin = vb.HalfCar(**HC_VEHICLE).as_linear()
        vb.LinearVehicle(lin.mass, lin.damping, lin.stiffness, lin.contact_matrix, lin.tyre_stiffness,
                         lin.tyre_damping, lin.axle_offsets, lin.dof_names, lateral_offsets=np.zeros(3))
