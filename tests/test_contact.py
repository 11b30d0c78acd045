"""Linear and smoothed unilateral contact."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb

from finite_differences import assert_directional_derivative


@pytest.mark.slow
def test_smooth_contact_equals_linear_when_wheel_never_lifts(hc_beam, hc_vehicle):
    road = vb.iso8608(jax.random.PRNGKey(3), "A", length=40.0, start=-10.0, patch_length=0.25)
    kw = dict(speed=10.0, dt=1e-3, road=road)
    lin = vb.simulate(hc_beam, hc_vehicle, contact=vb.LinearContact(), **kw)
    smooth = vb.simulate(hc_beam, hc_vehicle, contact=vb.SmoothContact(smoothing_length=1e-4), **kw)
    # Static tyre compressions are ~1.5–3.4 cm and the forces never drop below
    # ~half the static load, so the softplus deviates by ε·exp(−δ/ℓ) < 1e-30 N.
    assert float(lin.contact_force.min()) > 0.4 * float(lin.static_load.min())
    np.testing.assert_allclose(smooth.contact_force, lin.contact_force, rtol=1e-12)
    np.testing.assert_allclose(smooth.vehicle_acceleration, lin.vehicle_acceleration, rtol=1e-9, atol=1e-12)
    assert float(jnp.max(smooth.contact_residual)) < 1e-12


def _bump_profile(x0=8.0, height=0.04, width=0.6):
    x = jnp.linspace(-1.0, 40.0, 8201)
    bump = 0.5 * height * (1 - jnp.cos(2 * jnp.pi * (x - x0) / width))
    return vb.Profile(x, jnp.where((x > x0) & (x < x0 + width), bump, 0.0))


LIGHT_CAR = dict(body_mass=250.0, axle_mass=35.0, suspension_stiffness=2.0e4, tyre_stiffness=2.0e5,
                 suspension_damping=1.0e3)


@pytest.mark.slow
def test_lift_off_over_a_bump(qc_beam):
    veh = vb.QuarterCar(**LIGHT_CAR)
    kw = dict(speed=20.0, dt=2e-4, road=_bump_profile())
    smooth = vb.simulate(qc_beam, veh, contact=vb.SmoothContact(smoothing_length=1e-5), **kw)
    lin = vb.simulate(qc_beam, veh, contact=vb.LinearContact(), **kw)
    p = np.asarray(smooth.contact_force[:, 0])
    air = np.asarray(smooth.lift_off[:, 0])
    assert bool(smooth.finite)
    assert air.sum() > 20  # airborne for several milliseconds
    # Airborne: the tyre force is zero (softplus tail ε·exp(−gap/ℓ)).
    assert p[air].max() < 1e-3 * float(smooth.static_load[0])
    # The bilateral law pulls the wheel down instead: tension where the wheel flies.
    assert float(lin.contact_force.min()) < -0.1 * float(lin.static_load[0])
    # Away from the bump both laws agree.
    before = np.asarray(smooth.axle_position[:, 0]) < 7.5
    np.testing.assert_allclose(p[before], np.asarray(lin.contact_force[before, 0]), rtol=1e-9)
    assert float(smooth.contact_residual.max()) < 1e-8


@pytest.mark.slow
def test_gradient_through_lift_off_is_finite(qc_beam):
    def loss(kt):
        veh = vb.QuarterCar(**{**LIGHT_CAR, "tyre_stiffness": kt})
        res = vb.simulate(qc_beam, veh, speed=20.0, dt=2e-4, road=_bump_profile(),
                          contact=vb.SmoothContact(smoothing_length=1e-5), duration=0.6)
        return jnp.sum(res.vehicle_acceleration[:, 0] ** 2) * 2e-4

    g = jax.grad(loss)(2.0e5)
    assert np.isfinite(float(g))
    # Richardson at a relative step of 5e-4 (tests/finite_differences.py). Through lift-off the loss
    # is only as smooth as the softplus of width ℓ = 1e-5 m: its truncation bound is 1e-4 of the
    # derivative, and the check allows it up to 1e-3.
    assert_directional_derivative(g, jax.jit(loss), 2.0e5, 1.0, 1.0e2, sharpness=1e-3)


@pytest.mark.parametrize("m", [2, 3, 4, 6, 8, 9])
def test_contact_system_solve_matches_lapack(m):
    # The per-step contact system I + D S (D ≥ 0 diagonal, S positive semi-definite), batch axes last,
    # a batch shared by the matrix or by the right-hand side alone. Elimination without pivoting is
    # backward stable here (pivots ≥ 1), so the error is O(m·ε·cond(A)).
    from vbijax._small import solve_small

    rng = np.random.default_rng(m)
    g = rng.normal(size=(m, m, 5))
    a = np.eye(m)[:, :, None] + rng.uniform(0.0, 3.0, (m, 1, 5)) * np.einsum("ikb,jkb->ijb", g, g)
    b = rng.normal(size=(m, 5))
    for a_k, b_k, batch in ((a, b, 5), (a[:, :, 0], b, 5), (a, b[:, 0], 5), (a[:, :, 0], b[:, 0], 0)):
        x = np.asarray(solve_small(jnp.asarray(a_k), jnp.asarray(b_k))).reshape(m, -1)
        for k in range(max(batch, 1)):
            a_one = a_k[:, :, k] if a_k.ndim == 3 else a_k
            b_one = b_k[:, k] if b_k.ndim == 2 else b_k
            ref = np.linalg.solve(a_one, b_one)
            tol = 10 * m * np.finfo(float).eps * np.linalg.cond(a_one)
            assert np.max(np.abs(x[:, k] - ref)) <= tol * np.max(np.abs(ref))
