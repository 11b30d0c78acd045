"""Bending moment and shear force at stations (vbijax._section_forces), statically and in a run."""

import numpy as np
import pytest

import vbijax as vb

BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)
EPS = np.finfo(float).eps


def _static_nodal(bridge, dof, force):
    """Nodal displacements (n_dof,) under a downward ``force`` (N) on deflection DOF ``dof``: K⁻¹f on the
    free DOFs, and cond(K)."""
    free = bridge.free_dofs
    k = np.asarray(bridge.stiffness_matrix())[np.ix_(free, free)]
    f = np.zeros(bridge.n_dof)
    f[dof] = -force
    d = np.zeros(bridge.n_dof)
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
    d, cond = _static_nodal(beam, 2 * node, P)
    x = np.array([0.0, 1.7, a - 0.3, a + 0.2, 12.0, 15.99, L])
    moment = np.asarray(vb.bending_moment(beam, d, x))
    shear = np.asarray(vb.shear_force(beam, d, x))
    exact_m = np.where(x <= a, P * b * x / L, P * a * (L - x) / L)
    exact_v = np.where(x < a, P * b / L, -P * a / L)
    peak = P * a * b / L
    np.testing.assert_allclose(moment, exact_m, rtol=0, atol=10 * cond * EPS * peak)
    np.testing.assert_allclose(shear, exact_v, rtol=0, atol=10 * cond * EPS * P)


@pytest.mark.slow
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
    # A constant force crossing at v = 1 m/s: the bridge's response is the static one plus free
    # vibration of relative size about the speed parameter α = v/(2 f₁ L) (Frýba 1972, §1); with four modes
    # and the static correction (the default) the quasi-static part is exact, so M(x_s, t) = P·G_M(x_s, x_P(t))
    # within 4α of the peak, where four modes without the correction miss the left-out modes' statics.
    beam = vb.Beam.uniform(n_elements=20, **BEAM)
    f1 = float(np.asarray(beam.natural_frequencies())[0])
    speed, P, L = 1.0, 1.0e5, 21.3
    alpha = speed / (2 * f1 * L)
    sections = np.array([5.0, 10.65])
    res = vb.simulate(beam, vb.MovingForce(P), speed=speed, dt=1e-2, n_modes=4,
                      saveat=vb.SaveAt(sections=sections))
    xp = np.asarray(res.axle_position)[:, 0]
    # A load inside a section's own element is exact only at its nodes (first order in l_e there): off it.
    on = (xp[:, None] > 0) & (xp[:, None] < L) & (np.abs(xp[:, None] - sections[None, :]) > L / 20)
    xs = sections[None, :]
    g = np.where(xs <= xp[:, None], (L - xp[:, None]) * xs / L, xp[:, None] * (L - xs) / L)
    exact = P * g
    peak = P * L / 4
    err = np.abs(np.asarray(res.bending_moment) - exact)[on].max()
    assert err < 4 * alpha * peak, (err / peak, alpha)  # measured 0.0031 of peak, 4α = 0.0156 (0.048 without)
    plain = vb.simulate(beam, vb.MovingForce(P), speed=speed, dt=1e-2, n_modes=4, static_correction=False,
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
    with pytest.raises(ValueError, match="saveat.sections: vb.sweep does not store section forces yet"):
        vb.sweep(beam, vb.MovingForce(1e4), np.ones((2, 4)), speed=20.0, dt=5e-3,
                 saveat=vb.SaveAt(channels=("bending_moment",), sections=[10.0]))


def _deck():
    """Three girders 2.5 m apart on pinned ends, transverse members every 2.13 m."""
    return vb.Grillage.uniform(21.3, 3, 2.5, 10, 200e9 * 0.0842 / 3, 3e9, 5600.0 / 3, 600.0, 2e9, 2e8,
                               cross_spacing=2.13, damping_ratio=0.03)


@pytest.mark.slow
def test_girder_moments_of_a_deck_sum_to_the_static_moment():
    # A cut between supports crosses only the girders (torsion acts about x): by the equilibrium of the
    # part left of it, the girders' moments sum to the simple span's P·b·x/L and their shears to P·b/L,
    # however the transverse members share the load. Exact for nodal loads (Hermite), cond(K)·eps.
    deck = _deck()
    deck = deck.with_stiffness_factors(deck.zone_factors(girder=0, start=4.0, end=9.0, loss=0.4))
    L, P = 21.3, 1.0e5
    node = 0 * 11 + 7  # girder 0 (an edge girder), station 7
    d, cond = _static_nodal(deck, 3 * node, P)
    a = 7 * L / 10
    b = L - a
    x = np.array([1.0, 5.3, 12.0, 18.9])
    lines = np.asarray(deck.girder_y)
    sections = np.array([(xs, y) for xs in x for y in lines])
    m = np.asarray(vb.bending_moment(deck, d, sections)).reshape(x.size, lines.size)
    v = np.asarray(vb.shear_force(deck, d, sections)).reshape(x.size, lines.size)
    tol = 10 * cond * EPS
    np.testing.assert_allclose(m.sum(axis=1), np.where(x <= a, P * b * x / L, P * a * (L - x) / L), rtol=0,
                               atol=tol * P * a * b / L)
    np.testing.assert_allclose(v.sum(axis=1), np.where(x < a, P * b / L, -P * a / L), rtol=0, atol=tol * P)
    assert m[2, 0] > m[2, 1] > m[2, 2] > 0  # near the load, out of the damaged zone: the loaded girder carries most


@pytest.mark.slow
def test_a_deck_run_carries_its_girders_section_forces():
    deck = _deck()
    car = vb.FullCar(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
                     rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
                     front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0,
                     rear_distance=3.0, track_width=2.0)
    sections = [(10.65, -2.5), (10.65, 0.0), (5.0, 2.5)]
    res = vb.simulate(deck, car, speed=15.0, dt=2e-3, n_modes=None, lane_offset=1.0,
                      saveat=vb.SaveAt(sections=sections))
    nodal = np.asarray(res.modal_displacement) @ np.asarray(res.mode_shapes).T
    m = np.asarray(vb.bending_moment(deck, nodal, sections))
    np.testing.assert_allclose(res.bending_moment, m, rtol=0, atol=1e-12 * np.abs(m).max())
    with pytest.raises(ValueError, match=r"saveat.sections: on a deck, \(x, y\) with x in \[0, 21.3\] m and y on a"):
        vb.simulate(deck, car, speed=15.0, dt=2e-3, saveat=vb.SaveAt(sections=[(10.0, 1.0)]))
    with pytest.raises(ValueError, match="saveat.sections: a modal bridge has no member stiffness"):
        vb.simulate(deck.to_modal_bridge(20), car, speed=15.0, dt=2e-3, n_modes=None,
                    saveat=vb.SaveAt(sections=[(10.0, 0.0)]))


@pytest.mark.slow
def test_a_slow_force_on_a_deck_gives_the_static_moment_across_its_girders():
    # As on the beam: six of the deck's modes with the static correction, a force crossing at 1 m/s on
    # the centre girder; the girders' moments at midspan sum to P·G_M within 4α of the peak.
    deck = _deck()
    f1 = float(np.asarray(deck.natural_frequencies(1))[0])
    speed, P, L = 1.0, 1.0e5, 21.3
    alpha = speed / (2 * f1 * L)
    sections = [(10.65, y) for y in np.asarray(deck.girder_y)]
    res = vb.simulate(deck, vb.MovingForce(P), speed=speed, dt=1e-2, n_modes=6, saveat=vb.SaveAt(sections=sections))
    xp = np.asarray(res.axle_position)[:, 0]
    on = (xp > 0) & (xp < L) & (np.abs(xp - 10.65) > L / 10)  # off the sections' own elements
    exact = P * np.where(10.65 <= xp, (L - xp) * 10.65 / L, xp * (L - 10.65) / L)
    total = np.asarray(res.bending_moment).sum(axis=1)
    assert np.abs(total - exact)[on].max() < 4 * alpha * P * L / 4, alpha  # measured 0.0031 of peak, 4α = 0.0156
    plain = vb.simulate(deck, vb.MovingForce(P), speed=speed, dt=1e-2, n_modes=6, static_correction=False,
                        saveat=vb.SaveAt(sections=sections))
    assert np.abs(np.asarray(plain.bending_moment).sum(axis=1) - exact)[on].max() > 4 * alpha * P * L / 4  # 0.045
