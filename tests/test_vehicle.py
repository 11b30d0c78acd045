"""Vehicle models on rigid ground."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb


def test_half_car_rigid_ground_modes(hc_vehicle):
    f = np.asarray(hc_vehicle.natural_frequencies())
    np.testing.assert_allclose(f, [1.29, 2.18, 9.75, 15.37], atol=0.006)
    assert hc_vehicle.dof_names == ("bounce", "pitch", "front_axle", "rear_axle")


def test_static_loads_balance_weight(hc_vehicle):
    p = np.asarray(hc_vehicle.static_axle_loads(9.81))
    total = (12404.0 + 2 * 725.4) * 9.81
    assert p.sum() == pytest.approx(total, rel=1e-12)
    # a = b: the body weight splits evenly.
    assert p[0] == pytest.approx(p[1], rel=1e-12)


def test_quarter_car_two_dof_closed_form():
    mb, ma, ks, kt = 400.0, 50.0, 2e4, 2e5
    qc = vb.QuarterCar(body_mass=mb, axle_mass=ma, suspension_stiffness=ks, tyre_stiffness=kt)
    # Roots of mb·ma·ω⁴ − (mb(ks+kt) + ma·ks)ω² + ks·kt = 0.
    b = mb * (ks + kt) + ma * ks
    disc = math.sqrt(b * b - 4 * mb * ma * ks * kt)
    w2 = sorted([(b - disc) / (2 * mb * ma), (b + disc) / (2 * mb * ma)])
    np.testing.assert_allclose(qc.natural_frequencies(), np.sqrt(w2) / (2 * math.pi), rtol=1e-12)


def test_sprung_mass_frequency():
    assert float(vb.SprungMass(1200.0, 5e5).natural_frequencies()[0]) == pytest.approx(
        math.sqrt(5e5 / 1200.0) / (2 * math.pi), rel=1e-12)


def test_generic_vehicle_reproduces_half_car(hc_vehicle):
    lin = hc_vehicle.as_linear()
    generic = vb.LinearVehicle(lin.mass, lin.damping, lin.stiffness, lin.contact_matrix, lin.tyre_stiffness,
                               lin.tyre_damping, lin.axle_offsets, lin.dof_names)
    np.testing.assert_allclose(generic.natural_frequencies(), hc_vehicle.natural_frequencies(), rtol=1e-12)
    np.testing.assert_allclose(generic.rigid_translation(), [1, 0, 1, 1], atol=1e-12)


def three_axle_truck():
    """Rigid body (bounce, pitch) on three axles at +2, −2, −3.4 m from the CoM."""
    lever = np.array([2.0, -2.0, -3.4])
    n = 5
    m = np.diag([20000.0, 80000.0, 700.0, 1000.0, 1000.0])
    k = np.zeros((n, n))
    for j, (x, ks) in enumerate(zip(lever, [4e5, 1e6, 1e6])):
        e = np.zeros(n)
        e[0], e[1], e[2 + j] = 1.0, x, -1.0
        k += ks * np.outer(e, e)
    lmat = np.zeros((3, n))
    lmat[[0, 1, 2], [2, 3, 4]] = 1.0
    return vb.LinearVehicle(jnp.asarray(m), jnp.asarray(0.02 * k), jnp.asarray(k), jnp.asarray(lmat),
                            jnp.array([1.75e6, 3.5e6, 3.5e6]), jnp.zeros(3), jnp.asarray(lever[0] - lever),
                            ("bounce", "pitch", "axle1", "axle2", "axle3"))


def test_three_axle_truck_static_loads_balance_weight_and_moment():
    truck = three_axle_truck()
    p = np.asarray(truck.static_axle_loads(9.81))
    assert p.sum() == pytest.approx(9.81 * (20000 + 700 + 2000), rel=1e-12)
    # Moment about the CoM of the body: axle masses sit under the axles.
    lever = np.array([2.0, -2.0, -3.4])
    axle_weight = 9.81 * np.array([700.0, 1000.0, 1000.0])
    assert float(np.dot(p - axle_weight, lever)) == pytest.approx(0.0, abs=1e-6 * p.sum())
    assert np.all(p > 0)
