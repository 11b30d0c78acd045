"""Grillage decks: statics, modes, supports, damping and damage against closed forms and the 2D beam."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from closed_form import cross_beam_grillage, orthotropic_plate_deflection
from finite_differences import assert_directional_derivative

EPS = np.finfo(float).eps
L, EI, M, N = 20.0, 2.0e9, 5000.0, 20
GJ, RHO_IP = 1.0e8, 800.0


def _single_girder(supports="fork"):
    return vb.Grillage.uniform(L, 1, 0.0, N, EI, GJ, M, RHO_IP, 1.0, 1.0, supports=supports)


def _deck(**kw):
    """Five girders, 30 m, transverse members every 3 m."""
    args = dict(cross_spacing=3.0, damping_ratio=0.02)
    args.update(kw)
    return vb.Grillage.uniform(30.0, 5, 2.0, 30, 5e9, 5e8, 4000.0, 500.0, 1e9, 1e8, **args)


@pytest.mark.slow
def test_one_girder_equals_the_beam():
    g, beam = _single_girder(), vb.Beam.uniform(L, EI, 1.0, M, N)
    omega, phi = g.modes()
    phi = np.asarray(phi)
    # Torsion (w_y) and bending decouple; eigh leaves round-off of one in the other's modes.
    bending = np.abs(phi[2::3]).max(axis=0) < 1e-6 * np.abs(phi).max()
    fg, fb = np.asarray(omega)[bending] / (2 * math.pi), np.asarray(beam.natural_frequencies())
    # eigh is backward stable: each ω² to ~ n·eps·ω²_max, i.e. ω_k to ~ n·eps·(ω_max/ω_k)² relative.
    bound = 4 * fb.size * EPS * (max(fg.max(), fb.max()) / fb) ** 2
    assert fg.size == fb.size and np.all(np.abs(fg / fb - 1) <= np.minimum(bound, 1e-3))
    np.testing.assert_array_less(np.abs(fg[:10] / fb[:10] - 1), 1e-10)
    x = np.array([1.3, 7.1, 10.0, 16.4])
    wg = np.asarray(g.static_deflection(7.3, 0.0, 1e5, x, np.zeros(4)))
    wb = np.asarray(beam.static_deflection(7.3, 1e5, x))
    k = np.asarray(beam.stiffness_matrix())[np.ix_(beam.free_dofs, beam.free_dofs)]
    # Two solves of the same bending system: agreement to ~ cond(K)·eps.
    np.testing.assert_allclose(wg, wb, rtol=10 * np.linalg.cond(k) * EPS)
    sb = np.asarray(beam.mode_shapes(x, 5))
    sg = np.asarray(g.mode_shapes(x, np.zeros(4)))[:, np.flatnonzero(bending)[:5]]
    np.testing.assert_allclose(np.abs(sg), np.abs(sb), atol=1e-9 * np.abs(sb).max())


def test_girder_torsion_frequencies():
    # Fork-held girder in St Venant torsion: f_k = k/(2L)·√(GJ/ρI_p); linear elements with consistent
    # inertia overestimate ω by (kπ/N)²/24 to leading order.
    omega, phi = _single_girder().modes()
    phi = np.asarray(phi)
    torsion = np.abs(phi[0::3]).max(axis=0) < 1e-6 * np.abs(phi).max()
    f = np.asarray(omega)[torsion][:3] / (2 * math.pi)
    k = np.arange(1, 4)
    exact = k / (2 * L) * math.sqrt(GJ / RHO_IP)
    rel = f / exact - 1
    np.testing.assert_allclose(rel, (k * np.pi / N) ** 2 / 24, rtol=0.02)


def test_cross_beam_grillage_closed_form():
    length, ei_g, gj_g, s, ei_c, force, n = 24.0, 4e9, 3e8, 2.5, 6e8, 2e5, 8
    ei = np.r_[np.full(3 * n, ei_g), np.full(2, ei_c)]
    gj = np.r_[np.full(3 * n, gj_g), np.full(2, 1e7)]
    g = vb.Grillage.from_members(length, [-s, 0.0, s], n, ei, gj, 3000.0, 400.0, cross_stations=(n // 2,),
                                 supports="fork")
    d_mid, d_out, _ = cross_beam_grillage(force=force, length=length, EI_girder=ei_g, GJ_girder=gj_g, spacing=s,
                                          EI_cross=ei_c)
    x = np.array([length / 4, length / 2, length / 2, length / 2, length / 4])
    y = np.array([s, -s, 0.0, s, 0.0])
    w = np.asarray(g.static_deflection(length / 2, 0.0, force, x, y))
    # Hermite elements are exact for nodal point loads on prismatic members, and linear torsion
    # elements for nodal torques: the grillage is the closed form to round-off.
    r_out = 48 * ei_g * d_out / length**3  # the cross beam's load on an outer girder
    quarter = r_out * (length / 4) * (3 * length**2 - 4 * (length / 4) ** 2) / (48 * ei_g)
    r_mid = 48 * ei_g * d_mid / length**3
    quarter_mid = r_mid * (length / 4) * (3 * length**2 - 4 * (length / 4) ** 2) / (48 * ei_g)
    np.testing.assert_allclose(w, [quarter, d_out, d_mid, d_out, quarter_mid], rtol=1e-11)


def _plate_grillage(length, width, refine, D_x, D_y, gj_x, gj_y):
    """A grillage of ``6·refine + 1`` girders and ``8·refine`` elements, transverse members at every
    station, standing for a plate simply supported on all edges (Hambly 1991, ch. 5): each member
    carries the rigidities per unit width of its strip times the strip's width (half strips on the
    edges); fork ends, and along the two edge girders w and w_x held, the twist free."""
    n_el, n_g = 8 * refine, 6 * refine + 1
    a, b = length / n_el, width / (n_g - 1)
    strip_g = np.ones((n_g, n_el))
    strip_g[[0, -1]] = 0.5
    strip_c = np.ones((n_el + 1, n_g - 1))
    strip_c[[0, -1]] = 0.5
    ei = np.r_[(D_x * b * strip_g).ravel(), (D_y * a * strip_c).ravel()]
    gj = np.r_[(gj_x * b * strip_g).ravel(), (gj_y * a * strip_c).ravel()]
    supports = [vb.DeckSupport.fork(j, end) for j in range(n_g) for end in ("start", "end")]
    supports += [vb.DeckSupport(j, i * a, (True, True, False), jnp.zeros(3)) for j in (0, n_g - 1)
                 for i in range(1, n_el)]
    y = (np.arange(n_g) - 0.5 * (n_g - 1)) * b
    return vb.Grillage.from_members(length, y, n_el, ei, gj, 1000.0, 10.0, cross_stations=tuple(range(n_el + 1)),
                                    supports=supports)


@pytest.mark.slow
def test_fine_grillage_converges_to_the_orthotropic_plate_at_second_order():
    # The grillage's energy per unit area, ½[EI_g/b·w_xx² + EI_c/a·w_yy² + (GJ_g/b + GJ_c/a)·w_xy²], is
    # that of a Huber plate with D_x = EI_g/b, D_y = EI_c/a and 2H = GJ_g/b + GJ_c/a (Timoshenko &
    # Woinowsky-Krieger 1959, §86, with ν = 0), taken by lines b and a apart: a quadrature of the plate's
    # energy, whose error is O(h²) where the field is smooth (here at quarter points; at the load the
    # plate's r² log r field costs a log). Three grids, each twice as fine.
    length, width, force = 8.0, 6.0, 1e5
    D_x, D_y, gj_x, gj_y = 4e8, 1e8, 1e8, 6e7
    x, y = np.array([length / 4, length / 2, length / 2]), np.array([0.0, width / 4, 0.0])
    plate = orthotropic_plate_deflection(x, y + width / 2, force=force, load_x=length / 2, load_y=width / 2,
                                         length=length, width=width, D_x=D_x, D_y=D_y, H=0.5 * (gj_x + gj_y))
    err = []
    for refine in (1, 2, 4):
        g = _plate_grillage(length, width, refine, D_x, D_y, gj_x, gj_y)
        err.append(-np.asarray(g.static_deflection(length / 2, 0.0, force, x, y)) / plate - 1.0)
    err = np.array(err)
    order = np.log2(err[:-1] / err[1:])
    np.testing.assert_allclose(order[:, :2], 2.0, atol=0.3)  # the quarter points: second order
    assert np.all(order[:, 2] > 1.4), order  # under the load: h²·log h
    # Richardson's extrapolation of the two finest grids removes the h² term: what is left is far below
    # the finest grid's own error, so the limit is this plate and no other.
    extrapolated = (4 * err[2, :2] - err[1, :2]) / 3
    assert np.all(np.abs(extrapolated) < 0.1 * np.abs(err[2, :2])), (extrapolated, err)


@pytest.mark.slow
def test_symmetric_deck_symmetric_response_and_rayleigh_damping():
    g = _deck()
    w = np.asarray(g.static_deflection(11.0, 1.0, 1e5, [11.0, 11.0, 19.0, 19.0], [3.0, -1.0, 1.0, -1.0]))
    w_mirror = np.asarray(g.static_deflection(11.0, -1.0, 1e5, [11.0, 11.0, 19.0, 19.0], [-3.0, 1.0, -1.0, 1.0]))
    np.testing.assert_allclose(w, w_mirror, rtol=1e-10)
    omega = np.asarray(g.modes()[0])
    alpha, beta = (float(c) for c in g.rayleigh_coefficients())
    xi = alpha / (2 * omega) + beta * omega / 2
    rtol = 8 * EPS * (omega[-1] / omega[0]) ** 2  # two compiled eigensolves: eigh's round-off
    np.testing.assert_allclose(xi[:2], 0.02, rtol=rtol)
    other = _deck(damping_modes=(1, 3))
    alpha, beta = (float(c) for c in other.rayleigh_coefficients())
    np.testing.assert_allclose((alpha / (2 * omega) + beta * omega / 2)[[0, 2]], 0.02, rtol=rtol)


@pytest.mark.slow
def test_an_unsupported_girder_carried_by_transverse_members_is_stable():
    supports = [vb.DeckSupport.pinned(j, end) for j in (0, 2) for end in ("start", "end")]
    g = vb.Grillage.uniform(12.0, 3, 2.0, 6, 1e9, 1e8, 2000.0, 100.0, 1e9, 1e8, supports=supports)
    assert float(g.natural_frequencies(1)[0]) > 0.1
    # The unsupported middle girder hangs from the outer ones: it deflects more than they do at midspan.
    w = np.asarray(g.static_deflection(6.0, 0.0, 1e4, [6.0, 6.0], [0.0, 2.0]))
    assert w[0] < w[1] < 0


@pytest.mark.slow
def test_damage_lowers_frequencies_and_its_gradient_is_right():
    g = _deck(cross_spacing=6.0)
    f = g.zone_factors(4, 10.0, 12.5, 0.3)
    assert f.shape == (g.n_members,)
    # The girders' elements come first, girder by girder: the last girder's end at n_girder_members.
    assert g.n_girder_members == 5 * 30 and g.n_members == g.n_girder_members + 4 * len(g.cross_stations)
    girder = np.asarray(f[4 * 30:5 * 30])
    np.testing.assert_allclose(girder[10:12], 0.7)
    np.testing.assert_allclose(girder[12], 1 - 0.3 * 0.5)
    assert np.sum(np.asarray(f) < 1) == 3

    def first_frequency(factors):
        return g.with_stiffness_factors(factors).natural_frequencies(1)[0]

    assert float(first_frequency(f)) < float(first_frequency(jnp.ones(g.n_members)))
    direction = jax.random.uniform(jax.random.PRNGKey(0), (g.n_members,), minval=-1.0)
    base = 0.95 * f  # factors stay in (0, 1] over the steps: 0.66 ≤ base ≤ 0.95 and h·|d| ≤ 0.01
    assert_directional_derivative(jax.grad(first_frequency)(base) @ direction, first_frequency, base, direction,
                                  h=1e-2)
    batch = jnp.stack([f, jnp.ones(g.n_members), g.zone_factors(0, 3.0, 6.0, 0.5)])
    mapped = jax.jit(jax.vmap(first_frequency))(batch)
    # Two programs' round-off in ω₁ from eigh: ~ eps·(ω_max/ω₁)².
    f_all = np.asarray(g.natural_frequencies())
    np.testing.assert_allclose(mapped, [first_frequency(b) for b in batch], rtol=8 * EPS * (f_all[-1] / f_all[0]) ** 2)


@pytest.mark.parametrize("build, message", [
    (lambda: _single_girder(supports="pinned"), "mechanism: a rigid-body or twisting mode"),
    (lambda: vb.Grillage.from_members(10.0, [0.0, 2.0], 4, 1e9, 1e8, 1e3, 10.0,
                                      supports=[vb.DeckSupport.pinned(0, "start"), vb.DeckSupport.pinned(0, "end")]),
     r"girder line\(s\) \[1\] have no vertical support"),
    (lambda: vb.Grillage.from_members(10.0, [0.0, -2.0], 4, 1e9, 1e8, 1e3, 10.0), "girder_y: girder lines"),
    (lambda: _deck(cross_spacing=2.5), "cross_spacing: must be a multiple"),
    (lambda: _deck(supports=[vb.DeckSupport.pinned(0, 3.3)]), "supports: position must be a station"),
    (lambda: _deck(supports=[vb.DeckSupport.pinned(7, "end")]), r"supports: girder must lie in \[0, 4\]"),
    (lambda: _deck(supports="hinged"), "supports: unknown kind 'hinged'"),
    (lambda: _deck(damping_modes=(0, 2)), "damping_modes: must be an integer >= 1"),
    (lambda: vb.Grillage.from_members(10.0, [0.0, 2.0], 4, 1e9, 1e8, 1e3, 0.0), r"torsional_inertia \(girders\)"),
    (lambda: vb.Grillage.from_members(10.0, [0.0, 2.0], 4, 1e9, 1e8, 1e3, 10.0, cross_stations=(5,)),
     r"cross_stations: station indices must lie in \[0, 4\]"),
    (lambda: _deck().with_stiffness_factors(np.ones(3)), "stiffness_factors: must have shape"),
    (lambda: _deck().zone_factors(5, 1.0, 2.0, 0.2), r"girder: must lie in \[0, 4\]"),
    (lambda: vb.DeckSupport.spring(0, "end", vertical=-1.0), "DeckSupport.vertical"),
])
def test_bad_input_names_the_field(build, message):
    with pytest.raises(ValueError, match=message):
        build()


@pytest.mark.slow
def test_constructors_accept_tracers():
    def midspan(ei):
        g = vb.Grillage.uniform(12.0, 2, 2.0, 6, ei, 1e8, 2000.0, 100.0, 1e9, 1e8)
        return g.static_deflection(6.0, -1.0, 1e4, [6.0], [1.0])[0]

    assert float(jax.jit(midspan)(1e9)) == pytest.approx(float(midspan(1e9)), rel=1e-12)
