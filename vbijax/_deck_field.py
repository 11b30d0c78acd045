"""A deck's field at points (x, y): the interpolation rule of a grid of nodes.

A 3D deck's nodes form a grid: stations ``x_0 < … < x_{n_x−1}`` along the
span and lines ``y_0 < … < y_{n_y−1}`` across it (for a ``Grillage``, its
girder lines). Node (i, j) sits at (x_i, y_j) and has the flat index
``j·n_x + i`` (line by line). A nodal field carries at each node either the
deflection w alone, or w and its slopes ``w_x = ∂w/∂x`` and ``w_y = ∂w/∂y``
(DOFs ``3·node + (0, 1, 2)``).

At (x, y) in the cell [x_i, x_{i+1}] × [y_j, y_{j+1}], with ξ = (x − x_i)/a,
η = (y − y_j)/b, a and b the cell's sides:

* **with slopes** (the rule of the grillage's own members): along each line
  the girder's deflection w_j(x), cubic Hermite in (w, w_x) at its two
  nodes, and its twist θ_j(x) = w_y along the line, cubic Hermite in the
  twists at the two nodes and their slopes ``θ'_i``, each the derivative at
  station i of the quadratic through three neighbouring stations (i − 1, i,
  i + 1; the first or last three at an end; with two stations the secant);
  across, cubic Hermite in (w_j, θ_j) and (w_{j+1}, θ_{j+1}):

      w(x, y) = H₁(η) w_j(x) + b H₂(η) θ_j(x) + H₃(η) w_{j+1}(x) + b H₄(η) θ_{j+1}(x),

  H the Hermite cubics (``_beam.hermite``). On a girder line this is the
  girder element's field exactly, and at a station with a transverse member
  that member's field exactly. The twist is read by a C¹ rule rather than
  the St Venant element's own linear twist: the linear twist has a kink at
  every node, and a wheel off a girder line that crosses it gets a kick in
  its vertical acceleration, a spurious excitation at speed/element length
  that converges only as O(h) in the vehicle's response; the C¹ rule
  interpolates a smooth twist to O(h³) and agrees with the linear one at
  the nodes.
* **without slopes**: bilinear, ``w = Σ (1 − ξ or ξ)(1 − η or η) w_corner``.

With one line (a single girder) only the line's field is used and y must
equal y_0. The rule is linear in the nodal values: a point's value is
``Σ_k weight_k · field[index_k]``, and a force F at the point enters the
nodes as ``weight_k · F`` at ``index_k``, the transpose, so that the work
done by a moving force equals the work on the nodes (energy-consistent).

**Along a fixed line y** (a wheel's track) the rule with slopes separates:
the across weights H(η) are constants of the line, so the field there is a
beam-like field of two values per station. With ``W_i = H₁ w(i, j) + H₃ w(i, j+1)``,
``X_i`` the same of w_x, ``T_i = b H₂ w_y(i, j) + b H₄ w_y(i, j+1)`` and ``S_i``
the same of the twists' slopes θ'_i:

    w(x, y) = N₁(ξ) (W_i + T_i) + N₂(ξ) (X_i + S_i) + N₃(ξ) (W_{i+1} + T_{i+1}) + N₄(ξ) (X_{i+1} + S_{i+1})

with N the Hermite cubics in x: the pair (W + T, X + S) is read as a beam's
(w, θ) (``line_reduction`` gives the pair as rows over the DOFs,
``line_weights`` where a point on the line reads it).
Without slopes the line has one value per station, the across-interpolated
deflection, read linearly in x.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int

from ._beam import hermite


def twist_slope_rule(xs: Float[Array, " n_x"], k: Int[Array, "*shape"]
                     ) -> tuple[Int[Array, "*shape 3"], Float[Array, "*shape 3"]]:
    """The twist's slope θ'_k at station ``k`` as ``Σ weight·θ[station]`` over three stations (1/m).

    The derivative at x_k of the quadratic through stations (k − 1, k, k + 1),
    the first or last three at an end (module docstring); with two stations
    the secant (the third weight zero).
    """
    n = xs.shape[0]
    if n == 2:
        h = xs[1] - xs[0]
        weight = jnp.stack([-1.0 / h, 1.0 / h, jnp.zeros_like(h)])
        return (jnp.broadcast_to(jnp.array([0, 1, 1]), k.shape + (3,)),
                jnp.broadcast_to(weight, k.shape + (3,)))
    p = jnp.clip(k - 1, 0, n - 3)
    x0, x1, x2, t = xs[p], xs[p + 1], xs[p + 2], xs[k]
    # Derivatives at t of the three Lagrange quadratics.
    weight = jnp.stack([(2.0 * t - x1 - x2) / ((x0 - x1) * (x0 - x2)),
                        (2.0 * t - x0 - x2) / ((x1 - x0) * (x1 - x2)),
                        (2.0 * t - x0 - x1) / ((x2 - x0) * (x2 - x1))], axis=-1)
    return jnp.stack([p, p + 1, p + 2], axis=-1), weight


def _cell(grid: Float[Array, " n"], s: Float[Array, " n_points"]):
    """Cell index (0 … n − 2) and local coordinate ∈ [0, 1] of ``s`` on a sorted ``grid``."""
    i = jnp.clip(jnp.searchsorted(grid, s, side="right") - 1, 0, grid.shape[0] - 2)
    side = grid[i + 1] - grid[i]
    return i, jnp.clip((s - grid[i]) / side, 0.0, 1.0), side


def deck_weights(xs: Float[ArrayLike, " n_x"], ys: Float[ArrayLike, " n_y"], x: Float[ArrayLike, " n_points"],
                 y: Float[ArrayLike, " n_points"], slopes: bool
                 ) -> tuple[Int[Array, "n_points k"], Float[Array, "n_points k"]]:
    """The rule's flat indices and weights at points (x, y) (m): ``field(x, y) = Σ weights·field[index]``.

    ``slopes`` True: indices into DOFs ``3·node + d`` (d = 0 w, 1 w_x, 2 w_y),
    k = 24 (4 with one line; an index may repeat); False: into nodes, k = 4 (2 with one line).
    """
    xs, ys = jnp.asarray(xs), jnp.asarray(ys)
    x, y = jnp.atleast_1d(jnp.asarray(x, xs.dtype)), jnp.atleast_1d(jnp.asarray(y, xs.dtype))
    n_x = xs.shape[0]
    i, xi, a = _cell(xs, x)
    if ys.shape[0] == 1:
        lines, across = [jnp.zeros_like(i)], [jnp.ones_like(x)]
        twists = [jnp.zeros_like(x)]
    else:
        j, eta, b = _cell(ys, y)
        h = hermite(eta, b)
        lines, twists = [j, j + 1], [h[:, 1], h[:, 3]]
        across = [h[:, 0], h[:, 2]] if slopes else [1.0 - eta, eta]
    if slopes:
        hx = hermite(xi, a)
        # The twists' slopes at the cell's two stations: the same stations and weights on every line
        # (a single line has no twist to read).
        ends = ([(column, *twist_slope_rule(xs, station)) for station, column in ((i, 1), (i + 1, 3))]
                if ys.shape[0] > 1 else [])
    index, weight = [], []
    for line, w_line, w_twist in zip(lines, across, twists):
        left, right = line * n_x + i, line * n_x + i + 1
        if slopes:
            index += [3 * left, 3 * left + 1, 3 * right, 3 * right + 1]
            weight += [w_line * hx[:, 0], w_line * hx[:, 1], w_line * hx[:, 2], w_line * hx[:, 3]]
            if ys.shape[0] > 1:
                # The twist: Hermite in its nodal values and their slopes (twist_slope_rule).
                index += [3 * left + 2, 3 * right + 2]
                weight += [w_twist * hx[:, 0], w_twist * hx[:, 2]]
                for column, at, d in ends:
                    index += [3 * (line * n_x + at[:, q]) + 2 for q in range(3)]
                    weight += [w_twist * hx[:, column] * d[:, q] for q in range(3)]
        else:
            index += [left, right]
            weight += [w_line * (1.0 - xi), w_line * xi]
    return jnp.stack(index, axis=-1), jnp.stack(weight, axis=-1)


def evaluate(field: Float[Array, "n k"], index: Int[Array, "n_points m"], weight: Float[Array, "n_points m"]
             ) -> Float[Array, "n_points k"]:
    """The nodal ``field`` (flat, k columns) at the points whose rule is ``(index, weight)``."""
    return jnp.einsum("pm,pmk->pk", weight, field[index])


def spread(force: Float[Array, " n_points"], index: Int[Array, "n_points m"], weight: Float[Array, "n_points m"],
           n: int) -> Float[Array, " n"]:
    """Point forces onto the flat nodal vector of length ``n``: the transpose of ``evaluate``."""
    return jnp.zeros(n, weight.dtype).at[index].add(weight * force[:, None])


def line_reduction(xs: Float[ArrayLike, " n_x"], ys: Float[ArrayLike, " n_y"], y_lines: Float[ArrayLike, " n_l"],
                   slopes: bool = True) -> tuple[Int[Array, "n_l n_x q r"], Float[Array, "n_l n_x q r"]]:
    """The line values of each station on the lines ``y_lines`` as combinations of the nodal field
    (module docstring): flat indices and weights, r per value (unused ones weigh zero); value
    ``(l, i, q)`` is entry ``(l·n_x + i)·n_q + q`` of the flat line vector. With ``slopes`` n_q = 2,
    the beam-like pair (W + T, X + S) from the DOFs ``3·node + d``, r = 8 (X + S reads two girders'
    w_x and three stations' twists on each; W + T four entries and four zero weights); without,
    n_q = 1, ``W_i = (1 − η) w(i, j) + η w(i, j+1)`` from the nodes, r = 2."""
    xs, ys = jnp.asarray(xs), jnp.asarray(ys)
    y_lines = jnp.atleast_1d(jnp.asarray(y_lines, ys.dtype))
    n_x = xs.shape[0]
    station = jnp.arange(n_x)
    if ys.shape[0] == 1:
        j = upper = jnp.zeros(y_lines.shape, jnp.int32)
        h = jnp.zeros(y_lines.shape + (4,), ys.dtype).at[:, 0].set(1.0)  # the girder's own field, no twist
        eta = jnp.zeros(y_lines.shape, ys.dtype)
    else:
        j, eta, b = _cell(ys, y_lines)
        h = hermite(eta, b)
        upper = j + 1
    nodes = jnp.stack([j[:, None] * n_x + station, upper[:, None] * n_x + station], axis=-1)  # (n_l, n_x, 2)
    if not slopes:
        across = jnp.stack([1.0 - eta, eta], axis=-1)[:, None, None, :]  # (n_l, 1, 1, 2)
        index = nodes[:, :, None, :]
        return index, jnp.broadcast_to(across, index.shape)
    at, d = twist_slope_rule(xs, station)  # (n_x, 3)
    twist_nodes = jnp.concatenate([j[:, None, None] * n_x + at, upper[:, None, None] * n_x + at], axis=-1)
    # W + T: the two girders' w and twists at the station, padded to r with zero weights on w.
    value = jnp.concatenate([3 * nodes, 3 * nodes + 2, 3 * nodes, 3 * nodes], axis=-1)  # (n_l, n_x, 8)
    slope = jnp.concatenate([3 * nodes + 1, 3 * twist_nodes + 2], axis=-1)  # (n_l, n_x, 8)
    index = jnp.stack([value, slope], axis=2)  # (n_l, n_x, 2, 8)
    w_pair = jnp.broadcast_to(h[:, None, 0::2], nodes.shape)  # H₁, H₃ of the two girders' w (and w_x)
    t_pair = jnp.broadcast_to(h[:, None, 1::2], nodes.shape)  # b H₂, b H₄ of their twists
    value_w = jnp.concatenate([w_pair, t_pair, jnp.zeros_like(w_pair), jnp.zeros_like(w_pair)], axis=-1)
    slope_w = jnp.concatenate([w_pair, t_pair[..., :1] * d[None], t_pair[..., 1:] * d[None]], axis=-1)
    return index, jnp.stack([value_w, slope_w], axis=2)


def line_weights(xs: Float[ArrayLike, " n_x"], x: Float[ArrayLike, "*shape"], line: Int[ArrayLike, "*shape"],
                 slopes: bool = True) -> tuple[Int[Array, "*shape"], Float[Array, "*shape k"]]:
    """Points at ``x`` on lines ``line`` read k consecutive entries of the flat line vector of
    ``line_reduction``, the values at the cell's two stations: returns the first entry's index and the
    weights, with ``slopes`` the Hermite ``(N₁, N₂, N₃, N₄)`` for (W + T, X + S) (k = 4), as on a beam;
    without ``(1 − ξ, ξ)`` for W (k = 2) (module docstring)."""
    xs = jnp.asarray(xs)
    x = jnp.asarray(x, xs.dtype)
    i, xi, a = _cell(xs, x.reshape(-1))
    i, xi, a = (u.reshape(x.shape) for u in (i, xi, a))
    first = jnp.asarray(line) * xs.shape[0] + i
    if not slopes:
        return first, jnp.stack([1.0 - xi, xi], axis=-1)
    return first * 2, hermite(xi, a)
