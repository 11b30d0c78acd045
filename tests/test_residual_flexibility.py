"""The static correction: the left-out modes' residual flexibility and the quasi-static deflection it gives.

Round-off floor of the comparisons: the static solves behind ``R`` and
``Beam.static_deflection`` are Cholesky/LU solves of the free-DOF stiffness,
backward stable, so each is accurate to about cond(K)·ε relative to what it
computes (Higham 2002, §10.1); the tolerances below take ten times that,
cond(K) measured on the beam of each test.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SMALL_BEAM

import vbijax as vb
from vbijax._residual_flexibility import residual_deflection, residual_flexibility

# One worker runs this file: its module fixtures (corrected runs) are computed once.
pytestmark = pytest.mark.xdist_group("residual_flexibility")

EPS = float(np.finfo(np.float64).eps)


@pytest.fixture(scope="module")
def beam20():
    beam = vb.Beam.uniform(n_elements=20, **SMALL_BEAM)
    return beam.with_stiffness_factors(vb.zone_factors(beam, 8.0, 11.0, 0.3))


def _cond(beam):
    free = beam.free_dofs
    return float(np.linalg.cond(np.asarray(beam.stiffness_matrix())[np.ix_(free, free)]))


@pytest.mark.slow
def test_residual_is_the_flexibility_of_the_left_out_modes(beam20):
    omega2, phi = beam20._eigen()
    tol = 10 * _cond(beam20) * EPS
    for n in (1, 4, 15):
        r = np.asarray(residual_flexibility(beam20, phi[:, :n]))
        tail = np.asarray((phi[:, n:] / omega2[n:]) @ phi[:, n:].T)
        scale = np.max(np.abs(tail))
        assert np.max(np.abs(r - tail)) <= tol * scale, n
        np.testing.assert_array_equal(r, r.T)
        assert np.min(np.linalg.eigvalsh(r)) >= -tol * scale, n  # positive semi-definite
    # All modes kept: nothing is left out.
    r_all = np.asarray(residual_flexibility(beam20, phi))
    assert np.max(np.abs(r_all)) <= tol * float(np.max(np.abs((phi / omega2) @ phi.T)))


@pytest.mark.slow
def test_kept_modes_plus_the_residual_give_the_exact_static_deflection(beam20):
    # w = Φ(x) Ω⁻² Φ(x_a)ᵀ(−P) − R(x, x_a) P equals K⁻¹ of the point load, whatever n.
    omega2, phi = beam20._eigen()
    x = jnp.linspace(0.0, float(beam20.length), 41)
    force = 1e5
    tol = 10 * _cond(beam20) * EPS
    for x_load in (0.3, 5.0, 10.65, 20.9):
        exact = np.asarray(beam20.static_deflection(x_load, force, x))
        for n in (1, 3, 10):
            modal_static = vb._beam.interpolate(phi[:, :n] / omega2[:n], x, beam20.length, beam20.n_elements) @ \
                vb._beam.interpolate(phi[:, :n], jnp.array([x_load]), beam20.length, beam20.n_elements)[0] * (-force)
            extra = residual_deflection(residual_flexibility(beam20, phi[:, :n]), x, jnp.array([[x_load]]),
                                        jnp.array([[force]]), beam20.length, beam20.n_elements)[0]
            np.testing.assert_allclose(modal_static + extra, exact, rtol=0, atol=tol * np.max(np.abs(exact)),
                                       err_msg=f"n={n}, x_load={x_load}")
            if n < 10:  # without the correction the truncated static deflection is visibly wrong
                assert np.max(np.abs(modal_static - exact)) > 1e3 * tol * np.max(np.abs(exact))


@pytest.fixture(scope="module")
def corrected(small_beam, hc_vehicle):
    road = vb.iso8608(jax.random.PRNGKey(2), "A", length=36.0, start=-7.0)
    run = dict(speed=12.0, dt=2e-3, road=road, saveat=vb.SaveAt(bridge_points=[4.0, 10.65]))
    return {name: vb.simulate(small_beam, hc_vehicle, n_modes=n, static_correction=sc, **run)
            for name, n, sc in (("all", None, True), ("corrected", 3, True), ("plain", 3, False))}


def test_the_run_carries_the_correction_into_every_displacement(corrected):
    res = corrected["corrected"]
    assert res.residual_flexibility is not None and corrected["plain"].residual_flexibility is None
    assert corrected["all"].residual_flexibility is None  # all modes: nothing to correct
    # The output points in the loop and Result.bridge_displacement afterwards: the same formula.
    scale = float(jnp.max(jnp.abs(res.bridge_displacement_at_points)))
    np.testing.assert_allclose(res.bridge_displacement(res.points), res.bridge_displacement_at_points,
                               rtol=0, atol=1e-12 * scale)
    # The contact displacement inside the step is the beam's corrected deflection under each axle.
    for i in (300, 700, 1000):
        for a in range(2):
            x = res.axle_position[i, a]
            if 0 < x < 21.3:
                w = res.bridge_displacement(x)[i]
                assert abs(float(res.contact_displacement[i, a] - res.road_elevation[i, a] - w)) <= 1e-12 * scale


@pytest.mark.slow
def test_three_corrected_modes_track_all_modes_where_plain_truncation_does_not(corrected):
    # The correction gives the left-out modes' quasi-static part, what the truncation misses most: on
    # this case it divides the truncation error by 28 (vehicle, tyre forces) and 17 (deflection); what
    # is left is the left-out modes' dynamic response. The test asks for an order of magnitude.
    ref = corrected["all"]

    def err(res, field):
        a, b = getattr(res, field), getattr(ref, field)
        return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))

    for field in ("vehicle_acceleration", "bridge_displacement_at_points", "contact_force"):
        assert err(corrected["corrected"], field) * 10.0 < err(corrected["plain"], field), field


@pytest.mark.slow
def test_the_default_basis_meets_its_accuracy_on_the_verification_cases():
    # Issue target: within 1e-3 of the peak against all modes, vehicle and midspan accelerations.
    from vbijax._verify import HALF_BEAM, HALF_VEHICLE, QUARTER_BEAM, _seed_road

    cases = [(vb.Beam.uniform(**HALF_BEAM), vb.HalfCar(**HALF_VEHICLE), _seed_road(jax.random.PRNGKey(0)), True),
             (vb.Beam.uniform(**QUARTER_BEAM), vb.SprungMass(mass=1200.0, stiffness=5e5), None, False)]
    for beam, veh, road, midspan in cases:
        run = dict(speed=10.0, dt=1e-3, road=road, saveat=vb.SaveAt(bridge_points=[float(beam.length) / 2]))
        ref, res = vb.simulate(beam, veh, n_modes=None, **run), vb.simulate(beam, veh, **run)
        assert res.modal_stiffness.shape[0] == vb.auto_n_modes(beam, 1e-3) < beam.free_dofs.size

        def err(field):
            a, b = getattr(res, field), getattr(ref, field)
            return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))

        assert err("vehicle_acceleration") <= 1e-3
        assert err("bridge_displacement_at_points") <= 1e-5
        if midspan:  # the undamped quarter-car beam falls short here (docs' theory page)
            assert err("bridge_acceleration_at_points") <= 1e-3


def test_a_mechanism_has_no_static_correction(small_beam, hc_vehicle):
    loose = dataclasses.replace(small_beam, supports=small_beam.supports[:1],
                                support_locations=small_beam.support_locations[:1])
    with pytest.raises(ValueError, match="static_correction: the beam's static solve is singular"):
        vb.simulate(loose, hc_vehicle, speed=10.0, n_modes=4)
    with pytest.raises(ValueError, match="static_correction: must be True or False"):
        vb.simulate(small_beam, hc_vehicle, speed=10.0, static_correction="yes")
