"""Bending moment and shear force at stations (vbijax._section_forces), statically and in a run."""

import jax
import numpy as np
import pytest

import vbijax as vb

BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)
EPS = np.finfo(float).eps


def _static_nodal(beam, node, force):
    """Nodal displacements (n_dof,) under a downward ``force`` (N) at ``node``: K⁻¹f on the free DOFs."""
    free = beam.free_dofs
    k = np.asarray(beam.stiffness_matrix())[np.ix_(free, free)]
    f = np.zeros(beam.n_dof)
    f[2 * node] = -force
    d = np.zeros(beam.n_dof)
    d[free] = np.linalg.solve(k, f[free])
    return d, np.linalg.cond(k)


@pytest.mark.parametrize("damaged", [False, True])
def test_static_moment_and_shear_of_a_point_load_on_a_simple_span(damaged):
    # M(x) = P·b·x/L left of the load and P·a·(L − x)/L right of it, V = dM/dx = P·b/L and −P·a/L:
    # statically determinate, so the same on a damaged beam (the rows must use each element's damaged
    # EI). Hermite elements are exact for nodal loads: the error is the solve's, cond(K)·eps of the peak.
    beam = vb.Beam.uniform(n_elements=20, **BEAM)
    if damaged:
        beam = beam.with_stiffness_factors(vb.zone_factors(beam, 4.0, 9.0, 0.4))
    L, P, node = 21.3, 1.0e5, 7
    a = node * L / 20
    b = L - a
    d, cond = _static_nodal(beam, node, P)
    x = np.array([0.0, 1.7, a - 0.3, a + 0.2, 12.0, 15.99, L])
    moment = np.asarray(vb.bending_moment(beam, d, x))
    shear = np.asarray(vb.shear_force(beam, d, x))
    exact_m = np.where(x <= a, P * b * x / L, P * a * (L - x) / L)
    exact_v = np.where(x < a, P * b / L, -P * a / L)
    peak = P * a * b / L
    np.testing.assert_allclose(moment, exact_m, rtol=0, atol=10 * cond * EPS * peak)
    np.testing.assert_allclose(shear, exact_v, rtol=0, atol=10 * cond * EPS * P)


def test_a_run_carries_the_section_forces_of_its_nodal_displacements(tmp_path):
    # Without the correction the run's M and V are the rows applied to Φ q(t), to round-off.
    beam = vb.Beam.uniform(n_elements=10, **BEAM)
    car = vb.HalfCar(**{"body_mass": 12404.0, "pitch_inertia": 172160.0, "front_axle_mass": 725.4,
                        "rear_axle_mass": 725.4, "front_suspension_stiffness": 727812.0,
                        "rear_suspension_stiffness": 1969034.0, "front_tyre_stiffness": 1972900.0,
                        "rear_tyre_stiffness": 4735000.0, "front_distance": 3.0, "rear_distance": 3.0})
    sections = np.array([2.0, 10.65, 15.0])
    res = vb.simulate(beam, car, speed=15.0, dt=2e-3, n_modes=None, saveat=vb.SaveAt(sections=sections))
    nodal = np.asarray(res.modal_displacement) @ np.asarray(res.mode_shapes).T
    m = np.asarray(vb.bending_moment(beam, nodal, sections))
    v = np.asarray(vb.shear_force(beam, nodal, sections))
    np.testing.assert_allclose(res.bending_moment, m, rtol=0, atol=1e-12 * np.abs(m).max())
    np.testing.assert_allclose(res.shear_force, v, rtol=0, atol=1e-12 * np.abs(v).max())
    np.testing.assert_array_equal(res.sections, sections)
    # The channel form gives the same histories.
    out = vb.simulate(beam, car, speed=15.0, dt=2e-3, n_modes=None,
                      saveat=vb.SaveAt(channels=("bending_moment", "shear_force"), sections=sections))
    np.testing.assert_allclose(out["bending_moment"], res.bending_moment, rtol=1e-13, atol=1e-9)
    # Result files keep them, bit for bit.
    back = vb.load_result(vb.save_result(tmp_path / "run.npz", res))
    for name in ("sections", "bending_moment", "shear_force"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))


@pytest.mark.slow
def test_a_slow_force_gives_the_static_moment_at_every_instant():
    # A constant force crossing at v = 0.5 m/s: the bridge's response is the static one plus free
    # vibration of relative size about the speed parameter α = v/(2 f₁ L) (Frýba 1972, §1); with four modes
    # and the static correction (the default) the quasi-static part is exact, so M(x_s, t) = P·G_M(x_s, x_P(t))
    # within 4α of the peak, where four modes without the correction miss the left-out modes' statics.
    beam = vb.Beam.uniform(n_elements=20, **BEAM)
    f1 = float(np.asarray(beam.natural_frequencies())[0])
    speed, P, L = 0.5, 1.0e5, 21.3
    alpha = speed / (2 * f1 * L)
    sections = np.array([5.0, 10.65])
    res = vb.simulate(beam, vb.MovingForce(P), speed=speed, dt=5e-3, n_modes=4,
                      saveat=vb.SaveAt(sections=sections))
    xp = np.asarray(res.axle_position)[:, 0]
    # A load inside a section's own element is exact only at its nodes (first order in l_e there): off it.
    on = (xp[:, None] > 0) & (xp[:, None] < L) & (np.abs(xp[:, None] - sections[None, :]) > L / 20)
    xs = sections[None, :]
    g = np.where(xs <= xp[:, None], (L - xp[:, None]) * xs / L, xp[:, None] * (L - xs) / L)
    exact = P * g
    peak = P * L / 4
    err = np.abs(np.asarray(res.bending_moment) - exact)[on].max()
    assert err < 4 * alpha * peak, (err / peak, alpha)
    plain = vb.simulate(beam, vb.MovingForce(P), speed=speed, dt=5e-3, n_modes=4, static_correction=False,
                        saveat=vb.SaveAt(sections=sections))
    assert np.abs(np.asarray(plain.bending_moment) - exact)[on].max() > 4 * alpha * peak


def test_bad_sections_are_refused_by_name():
    beam = vb.Beam.uniform(n_elements=4, **BEAM)
    with pytest.raises(ValueError, match=r"saveat.sections: must lie in \[0, 21.3\] m"):
        vb.simulate(beam, vb.MovingForce(1e4), speed=20.0, dt=5e-3, saveat=vb.SaveAt(sections=[30.0]))
    with pytest.raises(ValueError, match="saveat.sections: give stations"):
        vb.SaveAt(channels=("bending_moment",))
    with pytest.raises(ValueError, match="saveat.sections: must be a sequence of finite"):
        vb.SaveAt(sections=[np.nan])
