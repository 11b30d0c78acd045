"""HHT-α: one step against the coupled equations solved densely, second-order convergence, energy behaviour."""

import math

import numpy as np
import pytest

import vbijax as vb

# One worker runs this file: the convergence studies of several fields share one α's runs and programs.
pytestmark = pytest.mark.xdist_group("integrator")

DTS = [4e-3, 2e-3, 1e-3]
DT_REF = 1.25e-4


def _run(beam, alpha, dt, acceleration_output="equilibrium"):
    # Two bridge modes keep ω·Δt ≤ 0.21 at the coarsest step: the asymptotic regime.
    return vb.simulate(beam, vb.SprungMass(1200.0, 5e5), speed=10.0, dt=dt, integrator=vb.HHT(alpha=alpha),
                       n_modes=2, duration=2.4, saveat=vb.SaveAt(acceleration=acceleration_output))


def _orders(beam, alpha, field, **kw):
    ref = np.asarray(getattr(_run(beam, alpha, DT_REF, **kw), field))[:: int(round(DTS[0] / DT_REF))]
    errs = []
    for dt in DTS:
        got = np.asarray(getattr(_run(beam, alpha, dt, **kw), field))[:: int(round(DTS[0] / dt))]
        errs.append(np.max(np.abs(got - ref)))
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:]))


@pytest.mark.slow
# The ends of HHT's range; an interior α (−0.3) is checked by the equilibrium-acceleration test below.
@pytest.mark.parametrize("alpha", [-1.0 / 3.0, 0.0])
@pytest.mark.parametrize("field", ["vehicle_displacement", "modal_displacement", "vehicle_velocity"])
def test_hht_second_order(qc_beam, alpha, field):
    orders = _orders(qc_beam, alpha, field)
    assert np.all((orders > 1.9) & (orders < 2.2)), orders


@pytest.mark.slow
@pytest.mark.parametrize("field", ["vehicle_acceleration", "modal_acceleration"])
def test_equilibrium_acceleration_second_order(qc_beam, field):
    # M⁻¹(F − C v − K u) from second-order u, v and F.
    orders = _orders(qc_beam, -0.3, field)
    assert np.all((orders > 1.9) & (orders < 2.2)), orders


@pytest.mark.slow
def test_algorithmic_acceleration_order(qc_beam):
    # Newmark's acceleration variable is second order; HHT's satisfies the
    # equation of motion at t_{n+1+α}, a lag of α·Δt, so it is first order
    # (Erlicher, Bonaventura & Bursi 2002).
    assert np.all(_orders(qc_beam, 0.0, "vehicle_acceleration", acceleration_output="algorithmic") > 1.9)
    orders = _orders(qc_beam, -0.3, "vehicle_acceleration", acceleration_output="algorithmic")
    assert np.all(orders < 1.6), orders


@pytest.mark.slow
def test_acceleration_outputs_agree_for_newmark(qc_beam):
    a = _run(qc_beam, 0.0, 2e-3)
    b = _run(qc_beam, 0.0, 2e-3, acceleration_output="algorithmic")
    scale = np.abs(np.asarray(b.vehicle_acceleration)).max()
    np.testing.assert_allclose(a.vehicle_acceleration, b.vehicle_acceleration, atol=1e-9 * scale)


def _modal_energy(res, beam):
    # With the simulation's own ω² (eigh is accurate to eps·ω²_max, ~1e-8 on mode 1).
    q, qd = np.asarray(res.modal_displacement), np.asarray(res.modal_velocity)
    return 0.5 * np.sum(qd**2 + np.asarray(res.modal_stiffness) * q**2, axis=1)


@pytest.mark.slow
def test_energy_conserved_in_free_vibration_at_alpha_zero(qc_beam):
    # The force leaves the span at 2.5 s; afterwards the undamped beam vibrates freely.
    res = vb.simulate(qc_beam, vb.MovingForce(1e5), speed=10.0, dt=1e-3, integrator=vb.HHT(alpha=0.0), duration=4.0)
    e = _modal_energy(res, qc_beam)[np.asarray(res.t) > 2.5 + 1e-9]
    assert e[0] > 0
    np.testing.assert_allclose(e, e[0], rtol=1e-11)


def test_hht_dissipates_energy_for_negative_alpha(qc_beam):
    res = vb.simulate(qc_beam, vb.MovingForce(1e5), speed=10.0, dt=1e-3, integrator=vb.HHT(alpha=-0.1), duration=4.0)
    e = _modal_energy(res, qc_beam)[np.asarray(res.t) > 2.5 + 1e-9]
    # Spectral radius < 1 for α < 0: the energy decays (the plain ½(q̇² + ω²q²)
    # oscillates within a period, so compare across 1.5 s, ~20 periods of mode 1).
    assert e[-1] < (1 - 1e-5) * e[0]


@pytest.mark.slow
@pytest.mark.parametrize("integrator", [vb.HHT(alpha=-0.3), vb.HHT(), vb.Newmark()])
def test_step_solves_the_coupled_alpha_equations(integrator):
    """One step from an arbitrary state against the HHT-α equations of the whole coupled system
    (bridge modes, half car, linear tyres) written out and solved densely: the step's
    constant-coefficient form is an exact rewriting, so they agree to round-off."""
    import jax
    import jax.numpy as jnp

    from conftest import HC_VEHICLE
    from vbijax._integrator import State
    from vbijax._simulate import _vehicles, prepare

    beam = vb.Beam.uniform(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03,
                           n_elements=10)
    dt = 2e-3
    system, stepper, _, rest, *_ = prepare(
        beam, _vehicles(vb.HalfCar(**HC_VEHICLE), 10.0, 0.0, 0.0), None, vb.LinearContact(), dt, 9.81,
        integrator=integrator, n_steps=1500, n_modes=6)
    drive = jax.tree_util.tree_map(lambda a: a[1200], rest)  # both axles on the span
    rng = np.random.default_rng(3)
    n, nv, m = 6, 4, 2
    q, qd, qdd, fq = (1e-3 * rng.standard_normal(n) for _ in range(4))
    y, yd, ydd = (1e-3 * rng.standard_normal(nv) for _ in range(3))
    p0 = 1e4 * (1.0 + rng.random(m))
    state = State(jnp.stack([q, qd, qdd, fq]), jnp.stack([y, yd, ydd]), jnp.asarray(p0), jnp.zeros(m),
                  jnp.zeros(()))
    new = integrator.step(system, stepper, state, drive)

    al, be, ga = integrator.alpha, integrator.beta, integrator.gamma
    a1, ks, kv = 1.0 + al, be * dt * dt, ga * dt
    wq, cq = np.asarray(system.bridge_stiffness), np.asarray(system.bridge_damping)
    mv, cv, kvm = (np.asarray(a) for a in (system.vehicle_mass, system.vehicle_damping, system.vehicle_stiffness))
    lmat, kt, ct = np.asarray(system.contact_matrix), np.asarray(system.tyre_stiffness), np.asarray(system.tyre_damping)
    ps, ds = np.asarray(system.static_load), np.asarray(system.static_compression)
    phi = np.asarray(system.contact_modes(drive))  # (m, n)
    road, rate = np.asarray(drive["road"]), np.asarray(drive["road_rate"])
    qp, qdp = q + dt * qd + dt * dt * (0.5 - be) * qdd, qd + dt * (1.0 - ga) * qdd
    yp, ydp = y + dt * yd + dt * dt * (0.5 - be) * ydd, yd + dt * (1.0 - ga) * ydd
    # Unknowns x = [q̈'; ÿ'; P']; every equation is linear in them.
    size = n + nv + m
    a_mat, rhs = np.zeros((size, size)), np.zeros(size)
    bq, by, bp = slice(0, n), slice(n, n + nv), slice(n + nv, size)
    # Bridge: q̈' + a₁(C q̇' + K q' + Φ_cᵀ P') − α(C q̇ + K q + ... − f_q) = 0, f = −Φ_cᵀ P.
    a_mat[bq, bq] = np.diag(1.0 + a1 * (kv * cq + ks * wq))
    a_mat[bq, bp] = a1 * phi.T
    rhs[bq] = -a1 * (cq * qdp + wq * qp) + al * (cq * qd + wq * q - fq)
    # Vehicle: M ÿ' + a₁(C ẏ' + K y' − Lᵀ(P' − P_s)) − α(C ẏ + K y − Lᵀ(P − P_s)) = 0.
    a_mat[by, by] = mv + a1 * (kv * cv + ks * kvm)
    a_mat[by, bp] = -a1 * lmat.T
    rhs[by] = -a1 * (cv @ ydp + kvm @ yp - lmat.T @ (-ps)) + al * (cv @ yd + kvm @ y - lmat.T @ (p0 - ps))
    # Tyres: P' = k(δ_s + r + Φ_c q' − L y') + c(ṙ + Φ_c q̇' − L ẏ').
    a_mat[bp, bp] = np.eye(m)
    a_mat[bp, bq] = -(kt * ks + ct * kv)[:, None] * phi
    a_mat[bp, by] = (kt * ks + ct * kv)[:, None] * lmat
    rhs[bp] = kt * (ds + road + phi @ qp - lmat @ yp) + ct * (rate + phi @ qdp - lmat @ ydp)
    x = np.linalg.solve(a_mat, rhs)
    qdd1, ydd1, p1 = x[bq], x[by], x[bp]
    expect = {"q": qp + ks * qdd1, "qd": qdp + kv * qdd1, "qdd": qdd1, "fq": -phi.T @ p1,
              "y": yp + ks * ydd1, "yd": ydp + kv * ydd1, "ydd": ydd1, "p": p1,
              "gap": road + phi @ (qp + ks * qdd1) - lmat @ (yp + ks * ydd1)}
    for name, want in expect.items():
        got = np.asarray(getattr(new, name))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.max(np.abs(want)), err_msg=name)


@pytest.mark.parametrize("omega_dt", [0.01, 0.1, 0.5, 1.5])
def test_frequency_error_of_the_trapezoidal_rule_in_closed_form(omega_dt):
    # The trapezoidal rule's amplification eigenvalues are (1 − Ω²/4 ± iΩ)/(1 + Ω²/4): phase 2·atan(Ω/2).
    exact = 2.0 * math.atan(omega_dt / 2.0) / omega_dt - 1.0
    # Round-off: the eigenvalue's phase is found to ~1e-15 absolute, i.e. ~1e-15/Ω in the relative error.
    floor = 1e-13 / omega_dt
    assert vb.HHT(alpha=0.0).frequency_error(omega_dt) == pytest.approx(exact, rel=0, abs=floor)
    assert vb.Newmark().frequency_error(omega_dt) == pytest.approx(exact, rel=0, abs=floor)


def test_frequency_error_of_hht_is_second_order_and_grows_with_dissipation():
    # HHT-α is second order: the error falls 4× per halved step; α < 0 lengthens the period further.
    e1, e2 = vb.HHT().frequency_error(0.1), vb.HHT().frequency_error(0.05)
    assert e1 < 0 and e2 < 0 and e1 / e2 == pytest.approx(4.0, rel=1e-2)
    assert vb.HHT().frequency_error(0.1) < vb.HHT(alpha=-0.1).frequency_error(0.1) < vb.HHT(alpha=0.0).frequency_error(0.1)
