"""HHT-α: second-order convergence and energy behaviour."""

import numpy as np
import pytest

import vbijax as vb

DTS = [4e-3, 2e-3, 1e-3]
DT_REF = 1.25e-4


def _run(beam, alpha, dt, acceleration_output="equilibrium"):
    # Two bridge modes keep ω·Δt ≤ 0.21 at the coarsest step: the asymptotic regime.
    return vb.simulate(beam, vb.SprungMass(1200.0, 5e5), speed=10.0, dt=dt, integrator=vb.HHT(alpha=alpha),
                       n_modes=2, duration=2.4, acceleration_output=acceleration_output)


def _orders(beam, alpha, field, **kw):
    ref = np.asarray(getattr(_run(beam, alpha, DT_REF, **kw), field))[:: int(round(DTS[0] / DT_REF))]
    errs = []
    for dt in DTS:
        got = np.asarray(getattr(_run(beam, alpha, dt, **kw), field))[:: int(round(DTS[0] / dt))]
        errs.append(np.max(np.abs(got - ref)))
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:]))


@pytest.mark.parametrize("alpha", [-1.0 / 3.0, -0.15, 0.0])
@pytest.mark.parametrize("field", ["vehicle_displacement", "modal_displacement", "vehicle_velocity"])
def test_hht_second_order(qc_beam, alpha, field):
    orders = _orders(qc_beam, alpha, field)
    assert np.all((orders > 1.9) & (orders < 2.2)), orders


@pytest.mark.parametrize("field", ["vehicle_acceleration", "modal_acceleration"])
def test_equilibrium_acceleration_second_order(qc_beam, field):
    # M⁻¹(F − C v − K u) from second-order u, v and F.
    orders = _orders(qc_beam, -0.3, field)
    assert np.all((orders > 1.9) & (orders < 2.2)), orders


def test_algorithmic_acceleration_order(qc_beam):
    # Newmark's acceleration variable is second order; HHT's satisfies the
    # equation of motion at t_{n+1+α}, a lag of α·Δt, so it is first order
    # (Erlicher, Bonaventura & Bursi 2002).
    assert np.all(_orders(qc_beam, 0.0, "vehicle_acceleration", acceleration_output="algorithmic") > 1.9)
    orders = _orders(qc_beam, -0.3, "vehicle_acceleration", acceleration_output="algorithmic")
    assert np.all(orders < 1.6), orders


def test_acceleration_outputs_agree_for_newmark(qc_beam):
    a = _run(qc_beam, 0.0, 2e-3)
    b = _run(qc_beam, 0.0, 2e-3, acceleration_output="algorithmic")
    scale = np.abs(np.asarray(b.vehicle_acceleration)).max()
    np.testing.assert_allclose(a.vehicle_acceleration, b.vehicle_acceleration, atol=1e-9 * scale)


def _modal_energy(res, beam):
    # With the simulation's own ω² (eigh is accurate to eps·ω²_max, ~1e-8 on mode 1).
    q, qd = np.asarray(res.modal_displacement), np.asarray(res.modal_velocity)
    return 0.5 * np.sum(qd**2 + np.asarray(res.modal_stiffness) * q**2, axis=1)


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
