"""Beam statics, modes, supports, damping and damage against closed forms."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from conftest import HC_BEAM, QC_BEAM


def test_static_midspan_deflection_matches_pl3_48ei(qc_beam):
    # Hermite elements are exact for a point load at a node (cubic between loads).
    P, L, EI = 1.0e5, 25.0, 2.75e10 * 0.12
    w = qc_beam.static_deflection(L / 2, P, L / 2)
    assert float(w[0]) == pytest.approx(-P * L**3 / (48 * EI), rel=1e-10)


def _ss_frequency(n, L, EI, m):
    return (n * math.pi / L) ** 2 * math.sqrt(EI / m) / (2 * math.pi)


@pytest.mark.parametrize("case, f1", [(QC_BEAM, 2.08), (HC_BEAM, 6.00)])
def test_simply_supported_frequencies(case, f1):
    beam = vb.Beam.uniform(**case)
    f = np.asarray(beam.natural_frequencies(5))
    exact = np.array([_ss_frequency(n, case["length"], case["E"] * case["I"], case["mass_per_length"])
                      for n in range(1, 6)])
    # Consistent-mass Hermite elements are Rayleigh–Ritz: frequencies lie above
    # the exact ones, with relative error ≈ (nπ/N)⁴/1440 for N elements.
    n = np.arange(1, 6)
    bound = (n * np.pi / case["n_elements"]) ** 4 / 1440
    rel = f / exact - 1
    # eigh is accurate to ~eps·ω²_max: ~1e-8 relative on mode 1.
    np.testing.assert_allclose(rel, bound, rtol=0.05, atol=1e-8)
    assert round(float(f[0]), 2) == f1
    assert np.all(np.diff(f) > 0)


def test_fixed_fixed_and_two_span_beams():
    L, EI, m = 20.0, 1e9, 1000.0
    fixed = vb.Beam.uniform(L, EI, 1.0, m, 40, supports=[("fixed", 0.0), ("fixed", "end")])
    # Clamped–clamped: (βL)² = 22.3733 (Blevins, Table 8-1).
    assert float(fixed.natural_frequencies(1)[0]) == pytest.approx(22.3733 / (2 * math.pi * L**2) * math.sqrt(EI / m),
                                                                   rel=1e-5)
    two = vb.Beam.uniform(2 * L, EI, 1.0, m, 40, supports=[("pinned", 0.0), ("roller", L), ("roller", "end")])
    # The antisymmetric mode of two equal continuous spans is that of one SS span.
    assert float(two.natural_frequencies(1)[0]) == pytest.approx(_ss_frequency(1, L, EI, m), rel=1e-6)


def test_stiff_spring_supports_approach_pins(qc_beam):
    k = 1e14
    springs = vb.Beam.uniform(**QC_BEAM, supports=[vb.Support.spring(0.0, vertical=k),
                                                   vb.Support.spring(25.0, vertical=k)])
    # Support flexibility adds ~ 2 EI/(k L³)·π⁴/... relative to the first mode: < 1e-6 here.
    np.testing.assert_allclose(springs.natural_frequencies(3), qc_beam.natural_frequencies(3), rtol=1e-6)


def test_rayleigh_damping_gives_ratio_on_modes_1_and_2():
    beam = vb.Beam.uniform(**HC_BEAM)
    a, b = beam.rayleigh_coefficients()
    f = np.asarray(beam.natural_frequencies())
    w = 2 * math.pi * f[:3]
    zeta = (float(a) / w + float(b) * w) / 2
    # Two compiled eigensolves (with and without the damage factors) agree to eigh's round-off,
    # ~eps·(ω_max/ω_k)² relative in ω_k.
    np.testing.assert_allclose(zeta[:2], 0.03, rtol=8 * np.finfo(float).eps * (f[-1] / f[0]) ** 2)
    assert zeta[2] > 0.03


def test_zone_factors_and_damage_lower_frequency(hc_beam):
    f = vb.zone_factors(hc_beam, start=10.0, end=12.5, loss=0.3)
    le = 21.3 / 50
    assert f.shape == (50,)
    # Integral of the loss over the span equals loss × zone length.
    assert float(jnp.sum(1 - f) * le) == pytest.approx(0.3 * 2.5, rel=1e-12)
    assert float(f.min()) == pytest.approx(0.7)
    damaged = hc_beam.with_stiffness_factors(f)
    assert float(damaged.natural_frequencies(1)[0]) < float(hc_beam.natural_frequencies(1)[0])
    # Rayleigh coefficients are those of the healthy beam.
    np.testing.assert_allclose(damaged.rayleigh_coefficients(), hc_beam.rayleigh_coefficients(), rtol=1e-12)


@pytest.mark.slow
def test_mode_shapes_are_mass_normalised(qc_beam):
    omega, phi = qc_beam.modes(6)
    m = qc_beam.mass_matrix()
    np.testing.assert_allclose(phi.T @ m @ phi, np.eye(6), atol=1e-10)
    x = jnp.linspace(0, 25.0, 11)
    shape = qc_beam.mode_shapes(x, 1)[:, 0]
    ref = np.sin(np.pi * np.asarray(x) / 25.0)
    np.testing.assert_allclose(np.asarray(shape) / float(shape[5]), ref, atol=1e-6)


@pytest.mark.slow
def test_subspace_modes_match_full_eigensolve(hc_beam):
    # One subspace step from the undamaged modes: Rayleigh–Ritz values are
    # upper bounds converging as (λ_i/λ_{p+1})²; measured ~1e-8 for 12 of 99 modes.
    for start, end, loss in [(10.0, 12.5, 0.3), (2.0, 4.0, 0.5)]:
        beam = hc_beam.with_stiffness_factors(vb.zone_factors(hc_beam, start, end, loss))
        w, phi = beam.modes(12, method="auto")
        w2_full, phi_full = beam._eigen()
        rel = np.asarray(w) / np.sqrt(np.asarray(w2_full[:12])) - 1
        assert np.all(rel > -1e-8) and np.all(rel < 1e-6)
        np.testing.assert_allclose(phi.T @ beam.mass_matrix() @ phi, np.eye(12), atol=1e-10)
        # Mode shapes agree up to sign.
        dots = np.abs(np.sum(np.asarray(phi * (beam.mass_matrix() @ phi_full[:, :12])), axis=0))
        np.testing.assert_allclose(dots, 1.0, atol=1e-6)


@pytest.mark.slow
def test_block_elimination_equals_a_dense_solve_with_interior_support_spring_and_damage():
    # The subspace step's K X = M Φ₀ by elimination over node blocks: fixed end (two identity
    # rows), an interior rigid support, an elastic support inside an element, damaged EI.
    from vbijax._beam import _node_blocks, _solve_node_blocks

    beam = vb.Beam.uniform(30.0, 2e11, 0.05, 4000.0, 30, supports=[
        ("fixed", 0.0), ("roller", 15.0), vb.Support.spring(22.5 + 0.3, vertical=5e7), ("roller", "end")])
    beam = beam.with_stiffness_factors(vb.zone_factors(beam, 4.0, 9.0, 0.4))
    free = np.zeros(beam.n_dof)
    free[beam.free_dofs] = 1.0
    rhs = np.random.default_rng(0).standard_normal((beam.n_dof, 5)) * free[:, None]
    diag, upper = _node_blocks(beam._element_stiffnesses(), free)
    x = np.asarray(_solve_node_blocks(diag, upper, jnp.asarray(rhs).reshape(-1, 2, 5))).reshape(beam.n_dof, 5)
    k = np.asarray(beam.stiffness_matrix())[np.ix_(beam.free_dofs, beam.free_dofs)]
    ref = np.linalg.solve(k, rhs[beam.free_dofs])
    # Both solves are backward stable: forward error ~ cond(K)·ε ≈ 1.6e4 · 2.2e-16, bounded at 1e-10.
    np.testing.assert_allclose(x[beam.free_dofs], ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    assert np.all(x[free == 0] == 0.0)


def test_node_block_product_equals_the_dense_matrix_product():
    # The subspace step's M X by node blocks, against the assembled mass (all DOFs, per-element
    # mass): the same sums in another order, so equal to round-off of the largest term.
    from vbijax._beam import _element_mass, _mul_node_blocks, _node_blocks

    beam = vb.Beam.from_elements(18.0, np.full(9, 2e11 * 0.05), np.linspace(3000.0, 5000.0, 9))
    x = np.random.default_rng(1).standard_normal((beam.n_dof, 4))
    blocks = _node_blocks(_element_mass(beam.mass_per_length, beam.element_length), np.ones(beam.n_dof))
    got = np.asarray(_mul_node_blocks(*blocks, jnp.asarray(x).reshape(-1, 2, 4))).reshape(beam.n_dof, 4)
    ref = np.asarray(beam.mass_matrix()) @ x
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
