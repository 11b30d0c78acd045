"""A grillage by stations: block-tridiagonal matrices, the subspace step from the undamaged modes, and
the wheels' tracks (the rule along a line), each against the dense computation it replaces."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from vbijax import _deck_model, _station_blocks
from vbijax._beam import undamaged_eigen
from vbijax._deck_field import deck_weights, evaluate, line_reduction, line_weights

EPS = np.finfo(float).eps


def _deck(n_girders=4):
    supports = [vb.DeckSupport.pinned(j, 0.0) for j in range(n_girders)] + \
               [vb.DeckSupport.spring(j, "end", 1e9, 0.0, 1e7) for j in range(n_girders)]
    g = vb.Grillage.uniform(24.0, n_girders, 2.0, 12, 5e9, 5e8, 4000.0, 500.0, 1e9, 1e8, cross_spacing=4.0,
                            damping_ratio=0.02, supports=supports)
    return g.with_stiffness_factors(g.zone_factors(0, 6.0, 10.0, 0.3))


def _dense(blocks):
    diag, upper = np.asarray(blocks.diag), np.asarray(blocks.upper)
    n_x, b = diag.shape[:2]
    a = np.zeros((n_x * b, n_x * b))
    for i in range(n_x):
        a[i * b:(i + 1) * b, i * b:(i + 1) * b] = diag[i]
        if i < n_x - 1:
            a[i * b:(i + 1) * b, (i + 1) * b:(i + 2) * b] = upper[i]
            a[(i + 1) * b:(i + 2) * b, i * b:(i + 1) * b] = upper[i].T
    return a


def _constrained(matrix, free):
    """The dense matrix with the constrained DOFs' rows and columns made the identity's."""
    out = np.zeros_like(matrix)
    out[np.ix_(free, free)] = matrix[np.ix_(free, free)]
    fixed = np.setdiff1d(np.arange(matrix.shape[0]), free)
    out[fixed, fixed] = 1.0
    return out


@pytest.mark.slow
def test_station_blocks_are_the_assembled_matrices_and_solve_them():
    g = _deck()
    order = g._station_order().ravel()
    assert sorted(order.tolist()) == list(range(g.n_dof))  # a permutation of every DOF
    for blocks, dense in ((g._stiffness_blocks(), g.stiffness_matrix()), (g._mass_blocks(), g.mass_matrix())):
        want = _constrained(np.asarray(dense), g.free_dofs)[np.ix_(order, order)]
        # The same member entries summed in another order: equal to a few ulps of the largest.
        np.testing.assert_allclose(_dense(blocks), want, rtol=0, atol=8 * EPS * np.abs(want).max())
    k = _dense(g._stiffness_blocks())
    rhs = np.random.default_rng(0).normal(size=(k.shape[0], 5))
    n_x, b = g._station_order().shape
    x = np.asarray(_station_blocks.solve(g._stiffness_blocks(), jnp.asarray(rhs.reshape(n_x, b, 5))))
    # Backward-stable elimination of an SPD system: forward error ~ cond(K)·eps.
    ref = np.linalg.solve(k, rhs)
    np.testing.assert_allclose(x.reshape(-1, 5), ref, rtol=0, atol=10 * np.linalg.cond(k) * EPS * np.abs(ref).max())
    y = np.asarray(_station_blocks.multiply(g._stiffness_blocks(), jnp.asarray(rhs.reshape(n_x, b, 5))))
    np.testing.assert_allclose(y.reshape(-1, 5), k @ rhs, rtol=0, atol=64 * EPS * np.abs(k).max() * np.abs(rhs).max())


@pytest.mark.slow
def test_the_subspace_step_gives_a_rayleigh_ritz_basis_of_the_damaged_deck():
    g = _deck()
    omega_exact = np.asarray(g.modes()[0])
    omega, phi = jax.jit(lambda d: d._modes(10, undamaged_eigen(g)))(g)
    omega, phi = np.asarray(omega), np.asarray(phi)
    k, m = np.asarray(g.stiffness_matrix()), np.asarray(g.mass_matrix())
    # A Rayleigh–Ritz basis: M-orthonormal, K-orthogonal with Φᵀ K Φ = Ω², to round-off of the solve.
    scale = np.linalg.cond(k[np.ix_(g.free_dofs, g.free_dofs)]) * EPS
    np.testing.assert_allclose(phi.T @ m @ phi, np.eye(10), rtol=0, atol=1e3 * EPS + scale)
    np.testing.assert_allclose(phi.T @ k @ phi / omega[-1] ** 2, np.diag((omega / omega[-1]) ** 2), rtol=0,
                               atol=1e3 * EPS + scale)
    # Ritz values bound the exact ones from above (the minimax principle). One step on p = 28 vectors
    # shrinks the undamaged modes' error by about (ω_10/ω_29)² ≈ 0.15: 1.6e-5 of ω at most, measured.
    assert np.all(omega >= omega_exact[:10] * (1 - 1e-12))
    np.testing.assert_array_less(omega / omega_exact[:10] - 1, 1e-4)


@pytest.mark.parametrize("slopes", [True, False], ids=["hermite", "bilinear"])
def test_a_point_on_a_track_reads_the_deck_rule_through_the_line_values(slopes):
    g = _deck()
    xs, ys = g.station_positions, g.girder_y
    y_lines = jnp.array([-2.6, 0.4, float(ys[-1])])
    rows = g.n_dof if slopes else g.n_nodes  # DOFs (w, w_x, w_y per node), or one value per node
    field = jnp.asarray(np.random.default_rng(1).normal(size=(rows, 3)))
    index, weight = (a.reshape(-1, a.shape[-1]) for a in line_reduction(xs, ys, y_lines, slopes))
    on_lines = _deck_model.on_tracks((index, weight), field)
    x = jnp.array([0.0, 1.3, 7.99, 12.0, 23.5, 24.0])
    for line, y in enumerate(np.asarray(y_lines)):
        want = evaluate(field, *deck_weights(xs, ys, x, jnp.full(x.shape, y), slopes=slopes))
        start, w = line_weights(xs, x, jnp.full(x.shape, line), slopes)
        assert w.shape[-1] == (4 if slopes else 2)  # a beam-like pair per station with slopes
        got = jnp.einsum("pk,pkc->pc", w, on_lines[start[:, None] + jnp.arange(w.shape[-1])])
        # Both are the same sums of products of the nodal values, regrouped: round-off only.
        np.testing.assert_allclose(got, want, rtol=0, atol=32 * EPS * float(jnp.abs(field).max()))


def test_the_mechanism_check_bounds_the_scaled_stiffness_from_above_and_finds_a_singular_one():
    rng = np.random.default_rng(0)
    n_x, b = 6, 4
    station = np.arange(n_x * b) // b
    band = np.abs(np.subtract.outer(station, station)) <= 1
    k = rng.normal(size=band.shape) * band
    k = k + k.T
    k = k + np.diag(np.abs(k).sum(axis=1) + 1.0)  # block tridiagonal, diagonally dominant: SPD

    def blocks(a):
        return (np.stack([a[i * b:(i + 1) * b, i * b:(i + 1) * b] for i in range(n_x)]),
                np.stack([a[i * b:(i + 1) * b, (i + 1) * b:(i + 2) * b] for i in range(n_x - 1)]))

    d = 1.0 / np.sqrt(np.diag(k))
    # Each Schur complement's least eigenvalue is at least the (scaled) matrix's: interlacing.
    scaled = d[:, None] * k * d[None, :]
    assert _station_blocks.least_schur_eigenvalue(*blocks(k)) >= np.linalg.eigvalsh(scaled)[0] * (1 - 1e-12)
    # K − u uᵀ/(uᵀ K⁻¹ u) is singular (its null vector K⁻¹u) and, with u on the last two stations, still
    # block tridiagonal.
    u = np.zeros(n_x * b)
    u[-2 * b:] = rng.normal(size=2 * b)
    singular = k - np.outer(u, u) / (u @ np.linalg.solve(k, u))
    assert np.allclose(singular * ~band, 0.0)
    assert _station_blocks.least_schur_eigenvalue(*blocks(singular)) < 1e-12
