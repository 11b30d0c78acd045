"""The deck rule at (x, y), and bridges given by their modes (ModalBridge, files) against the Grillage."""

import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from vbijax._deck_field import deck_weights, evaluate, spread

XS = np.array([0.0, 1.5, 2.0, 4.0, 7.0])
YS = np.array([-2.0, -0.5, 1.0, 3.0])


def _cubic_field(x, y):
    """A field the rule with slopes reproduces exactly: cubic along each line, twist quadratic in x
    (w_y = c + d x + e x² + 3f y² + 3g x y²), cubic across."""
    w = 0.3 + 0.2 * x - 0.7 * y + 0.4 * x * y + 0.05 * x**3 - 0.09 * y**3 + 0.02 * x * y**3 + 0.01 * x**2 * y
    wx = 0.2 + 0.4 * y + 0.15 * x**2 + 0.02 * y**3 + 0.02 * x * y
    wy = -0.7 + 0.4 * x - 0.27 * y**2 + 0.06 * x * y**2 + 0.01 * x**2
    return w, wx, wy


def _nodal(fields):
    gx, gy = np.meshgrid(XS, YS)  # line by line: node j·n_x + i
    return np.stack([f(gx.ravel(), gy.ravel()) for f in fields], axis=-1)


def test_the_rule_reproduces_the_fields_it_is_built_from():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0.0, 7.0, 50), rng.uniform(-2.0, 3.0, 50)
    gx, gy = np.meshgrid(XS, YS)
    w, wx, wy = _cubic_field(gx.ravel(), gy.ravel())
    with_slopes = np.stack([w, wx, wy], axis=-1).reshape(-1, 1)
    got = evaluate(jnp.asarray(with_slopes), *deck_weights(XS, YS, x, y, slopes=True))[:, 0]
    np.testing.assert_allclose(got, _cubic_field(x, y)[0], rtol=1e-13, atol=1e-13)
    # Bilinear: exact for a + b x + c y + d x y.
    bilinear = (1.0 + 2.0 * gx - 3.0 * gy + 0.5 * gx * gy).reshape(-1, 1)
    got = evaluate(jnp.asarray(bilinear), *deck_weights(XS, YS, x, y, slopes=False))[:, 0]
    np.testing.assert_allclose(got, 1.0 + 2.0 * x - 3.0 * y + 0.5 * x * y, rtol=1e-13, atol=1e-13)


def test_the_rule_is_smooth_across_stations_off_the_girder_lines():
    # The twist is read C¹ along x (the quadratic slopes of vbijax._deck_field), so the field's x-slope
    # at a station is the same from both sides: one-sided quotients over δ differ by O(δ·w_xx) (a kink
    # would leave O(1)) plus round-off O(ε/δ).
    field = jnp.asarray(np.random.default_rng(2).normal(size=(3 * XS.size * YS.size, 1)))
    delta = 1e-6
    for y in (-1.3, 0.2, 2.4):  # between girder lines
        x = np.repeat(XS[1:-1], 3) + np.tile([-delta, 0.0, delta], XS.size - 2)
        w = np.asarray(evaluate(field, *deck_weights(XS, YS, x, np.full(x.shape, y), slopes=True))[:, 0])
        left, mid, right = w[0::3], w[1::3], w[2::3]
        np.testing.assert_allclose((right - mid) / delta, (mid - left) / delta, rtol=0, atol=1e-4)


def test_forces_enter_the_nodes_by_the_transpose():
    # Work consistency: the work of a point force F on the field equals that of the nodal loads.
    rng = np.random.default_rng(1)
    x, y, force = rng.uniform(0.0, 7.0, 6), rng.uniform(-2.0, 3.0, 6), rng.normal(size=6)
    field = rng.normal(size=(3 * XS.size * YS.size, 1))
    index, weight = deck_weights(XS, YS, x, y, slopes=True)
    nodal = spread(jnp.asarray(force), index, weight, field.shape[0])
    assert float(nodal @ field[:, 0]) == pytest.approx(float(force @ evaluate(jnp.asarray(field), index, weight)[:, 0]),
                                                       rel=1e-12)


def _deck():
    return vb.Grillage.uniform(18.0, 3, 2.5, 12, 4e9, 4e8, 4000.0, 400.0, 1e9, 1e8, cross_spacing=3.0,
                               damping_ratio=0.02)


@pytest.mark.slow
def test_a_grillage_converts_exactly():
    g = _deck()
    bridge = g.to_modal_bridge()
    x, y = np.array([2.2, 9.0, 13.1, 17.9]), np.array([-2.4, 0.3, 1.7, 2.5])
    np.testing.assert_allclose(bridge.mode_shapes(x, y), g.mode_shapes(x, y), rtol=0, atol=1e-14)
    # All modes: the modal sum is the static solution, to the round-off of 1/ω² over the spectrum.
    w_modes = np.asarray(bridge.static_deflection(7.7, -1.1, 1e5, x, y))
    w_direct = np.asarray(g.static_deflection(7.7, -1.1, 1e5, x, y))
    np.testing.assert_allclose(w_modes, w_direct, rtol=1e-8 * np.abs(w_direct).max() / np.abs(w_direct).min())
    omega = np.asarray(g.modes()[0])
    alpha, beta = (float(c) for c in g.rayleigh_coefficients())
    np.testing.assert_allclose(bridge.damping_ratios, alpha / (2 * omega) + beta * omega / 2, rtol=1e-12)
    few = g.to_modal_bridge(6)
    assert few.n_modes == 6 and few.shapes.shape == (3 * g.n_nodes, 6)


@pytest.mark.slow
def test_files_round_trip(tmp_path):
    g = _deck()
    bridge = g.to_modal_bridge(8)
    nodes = np.asarray(g.node_coordinates)
    shapes = np.asarray(bridge.shapes).reshape(g.n_nodes, 3, 8)
    rng = np.random.default_rng(2)
    order = rng.permutation(g.n_nodes)  # an FE code's own node order
    np.savez(tmp_path / "deck.npz", nodes=nodes[order], shapes=shapes[order, 0], slopes_x=shapes[order, 1],
             slopes_y=shapes[order, 2], frequencies=np.asarray(bridge.frequencies),
             damping_ratios=np.asarray(bridge.damping_ratios))
    read = vb.read_modal_bridge(tmp_path / "deck.npz")
    x, y = np.array([1.0, 8.8]), np.array([0.5, -2.5])
    np.testing.assert_allclose(read.mode_shapes(x, y), bridge.mode_shapes(x, y), rtol=0, atol=1e-15)
    header = "x,y," + ",".join(f"mode_{k + 1}" for k in range(8))
    np.savetxt(tmp_path / "shapes.csv", np.column_stack([nodes[order], shapes[order, 0]]), delimiter=",",
               header=header, comments="", fmt="%.17g")
    np.savetxt(tmp_path / "modes.csv", np.column_stack([bridge.frequencies, bridge.damping_ratios]),
               delimiter=",", header="frequency_hz,damping_ratio", comments="", fmt="%.17g")
    csv = vb.read_modal_bridge(tmp_path / "shapes.csv", modes=tmp_path / "modes.csv")
    assert not csv.has_slopes
    # Without slopes the rule is bilinear: exact at the nodes.
    at_nodes = np.asarray(csv.mode_shapes(nodes[:, 0], nodes[:, 1]))
    np.testing.assert_allclose(at_nodes, shapes[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(csv.frequencies, bridge.frequencies, rtol=1e-15)


def _lumped():
    """A 3 × 2 grid with lumped vertical masses and modes normalised to them."""
    nodes = np.array([[x, y] for y in (0.0, 2.0) for x in (0.0, 5.0, 10.0)])
    mass = np.diag(np.full(6, 1000.0))
    shapes = np.linalg.qr(np.random.default_rng(3).normal(size=(6, 3)))[0] / np.sqrt(1000.0)
    return nodes, shapes, mass


@pytest.mark.parametrize("change, message", [
    (dict(shapes=np.ones((5, 3))), r"shapes: must have shape \(n_nodes=6, n_modes\)"),
    (dict(frequencies=[1.0, -2.0, 3.0]), "frequencies: must be finite and > 0"),
    (dict(frequencies=[1.0, 2.0]), r"frequencies: must have shape \(3,\)"),
    (dict(scale=1.1), r"shapes: not mass-normalised: \(ΦᵀMΦ\)\[\d, \d\] = 1.21, expected 1"),
    (dict(nodes=np.array([[0, 0], [5, 0], [10, 0], [0, 2], [5, 2], [9, 2]], float)), "nodes: must form a grid"),
    (dict(slopes_x=np.zeros((6, 3))), "slopes_x/slopes_y: give both"),
    (dict(damping_ratios=[0.02, -0.1, 0.0]), "damping_ratios: must be finite and >= 0"),
])
def test_bad_modal_bridges_name_the_field(change, message):
    nodes, shapes, mass = _lumped()
    args = dict(nodes=nodes, shapes=shapes * change.pop("scale", 1.0), frequencies=[1.0, 2.0, 3.0],
                mass_matrix=mass)
    args.update(change)
    with pytest.raises(ValueError, match=message):
        vb.ModalBridge.from_nodes(**args)


def test_bad_files_name_the_file(tmp_path):
    np.savez(tmp_path / "partial.npz", nodes=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="missing shapes, frequencies"):
        vb.read_modal_bridge(tmp_path / "partial.npz")
    (tmp_path / "shapes.csv").write_text("x,y,m1\n0,0,1\n1,0,oops\n")
    (tmp_path / "modes.csv").write_text("f,xi\n1.0,0.02\n")
    with pytest.raises(ValueError, match="row 3 is not numeric"):
        vb.read_modal_bridge(tmp_path / "shapes.csv", modes=tmp_path / "modes.csv")
    with pytest.raises(ValueError, match="needs its modes file"):
        vb.read_modal_bridge(tmp_path / "shapes.csv")
    (tmp_path / "shapes.csv").write_text("x,y,m1,m2\n0,0,1,1\n1,0,1,2\n")
    with pytest.raises(ValueError, match="lists 1 modes, but .* has 2 shape columns"):
        vb.read_modal_bridge(tmp_path / "shapes.csv", modes=tmp_path / "modes.csv")
