"""A bridge given by its modes: deck nodes, vertical mode shapes, frequencies and damping, from any FE code.

The deck nodes must form a grid (every station x along the span on every
line y across it, in any order); shapes are read at a point (x, y) by
``_deck_field``'s rule: bilinear in the vertical values, or, when the node
slopes ``∂φ/∂x`` and ``∂φ/∂y`` are given too, the grillage's own Hermite
rule, so that a ``Grillage`` converts exactly (``Grillage.to_modal_bridge``).
A force at (x, y) enters the modal equations through the transpose of the
same rule: ``f_k = φ_k(x, y)·F``.

Mode shapes must be mass-normalised (``φᵀ M φ = I``): the modal equations
are then ``q̈_k + 2ξ_k ω_k q̇_k + ω_k² q_k = f_k``. Where a mass matrix of
the nodes' vertical DOFs is given (a lumped-mass model), this is checked.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _validate as v
from ._deck_field import deck_weights, evaluate

#: m: node coordinates this close are one grid station or line (FE exports round differently).
GRID_TOLERANCE = 1e-6
#: Largest |ΦᵀMΦ − I| entry accepted as mass-normalised.
NORMALISATION_TOLERANCE = 1e-6


@partial(jax.tree_util.register_dataclass,
         data_fields=["stations", "lines", "shapes", "frequencies", "damping_ratios"], meta_fields=["has_slopes"])
@dataclasses.dataclass(frozen=True)
class ModalBridge:
    """Deck modes on a grid of nodes (module docstring).

    ``stations`` (n_x,) and ``lines`` (n_y,): the grid's x and y (m,
    ascending); ``shapes`` (n_grid, n_modes): mass-normalised shapes on the
    grid in ``_deck_field``'s layout, the vertical value per node (1/√kg),
    or with ``has_slopes`` the three values (w, ∂/∂x, ∂/∂y) per node;
    ``frequencies`` (n_modes,) in Hz; ``damping_ratios`` (n_modes,).
    Build it with ``from_nodes`` or ``read_modal_bridge``.
    """

    stations: Float[Array, " n_x"]
    lines: Float[Array, " n_y"]
    shapes: Float[Array, "n_grid n_modes"]
    frequencies: Float[Array, " n_modes"]
    damping_ratios: Float[Array, " n_modes"]
    has_slopes: bool

    @classmethod
    def from_nodes(cls, nodes: Float[ArrayLike, "n_nodes 2"], shapes: Float[ArrayLike, "n_nodes n_modes"],
                   frequencies: Float[ArrayLike, " n_modes"], damping_ratios: Float[ArrayLike, ""] | Float[
                       ArrayLike, " n_modes"] = 0.0, slopes_x: Float[ArrayLike, "n_nodes n_modes"] | None = None,
                   slopes_y: Float[ArrayLike, "n_nodes n_modes"] | None = None,
                   mass_matrix: Float[ArrayLike, "n_nodes n_nodes"] | None = None) -> "ModalBridge":
        """A modal bridge from node coordinates (x, y) in m and the modes at them.

        ``shapes`` the vertical mass-normalised shapes (n_nodes, n_modes);
        ``slopes_x``/``slopes_y`` their slopes (both or neither);
        ``frequencies`` in Hz, > 0; ``damping_ratios`` per mode or one for
        all, ≥ 0; ``mass_matrix`` (n_nodes, n_nodes) of the vertical
        DOFs, when given, checks the normalisation. The nodes must be concrete.
        """
        xy = np.asarray(nodes, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 2:
            raise ValueError(f"nodes: must have shape (n_nodes, 2) with n_nodes >= 2, got {xy.shape}")
        if not np.all(np.isfinite(xy)):
            raise ValueError("nodes: coordinates must be finite")
        n_nodes = xy.shape[0]
        phi = v.as_float(shapes)
        if phi.ndim != 2 or phi.shape[0] != n_nodes or phi.shape[1] < 1:
            raise ValueError(f"shapes: must have shape (n_nodes={n_nodes}, n_modes), got {tuple(phi.shape)}")
        n_modes = phi.shape[1]
        freq = v.as_float(frequencies)
        v.check_shape("frequencies", freq, (n_modes,))
        v.check_positive("frequencies", freq)
        xi = v.as_float(damping_ratios)
        xi = jnp.broadcast_to(xi, (n_modes,)) if xi.ndim == 0 else xi
        v.check_shape("damping_ratios", xi, (n_modes,))
        v.check_nonnegative("damping_ratios", xi)  # Rayleigh damping overdamps high modes: ξ > 1 is allowed
        if (slopes_x is None) != (slopes_y is None):
            raise ValueError("slopes_x/slopes_y: give both node slopes of the shapes, or neither")
        if mass_matrix is not None:
            _check_normalised(phi, mass_matrix, n_nodes)
        stations, lines, order = _grid(xy)
        values = [phi] if slopes_x is None else [phi, _slopes("slopes_x", slopes_x, phi.shape),
                                                 _slopes("slopes_y", slopes_y, phi.shape)]
        grid_shapes = jnp.stack([a[order] for a in values], axis=1).reshape(-1, n_modes)
        return cls(v.as_float(stations), v.as_float(lines), grid_shapes, freq, xi, slopes_x is not None)

    @property
    def n_modes(self) -> int:
        return self.shapes.shape[1]

    @property
    def omega(self) -> Float[Array, " n_modes"]:
        """Angular frequencies (rad/s)."""
        return 2.0 * math.pi * self.frequencies

    def weights(self, x: Float[ArrayLike, " n_points"], y: Float[ArrayLike, " n_points"]):
        """The deck rule's (indices, weights) at points (x, y) (m)."""
        return deck_weights(self.stations, self.lines, x, y, slopes=self.has_slopes)

    def mode_shapes(self, x: Float[ArrayLike, " n_points"], y: Float[ArrayLike, " n_points"]
                    ) -> Float[Array, "n_points n_modes"]:
        """Mass-normalised mode shapes at points (x, y) (m): ``(n_points, n_modes)``."""
        return evaluate(self.shapes, *self.weights(x, y))

    def static_deflection(self, load_x, load_y, force, x: Float[ArrayLike, " n_points"],
                          y: Float[ArrayLike, " n_points"]) -> Float[Array, " n_points"]:
        """Deflection (m) at (x, y) under a downward ``force`` (N) at (load_x, load_y): ``−Σ_k φ_k φ_k(load) F/ω_k²``.

        With every mode of a model this is its static solution; with some,
        the truncated modal sum.
        """
        at_load = self.mode_shapes(load_x, load_y)[0]
        return -(self.mode_shapes(x, y) @ (at_load / self.omega**2)) * v.as_float(force)


def _grid(xy: np.ndarray):
    """The grid's stations and lines (ascending) and, for each grid node in ``_deck_field``'s order, its row."""
    stations, ix = _clusters(xy[:, 0])
    lines, iy = _clusters(xy[:, 1])
    if stations.size < 2:
        raise ValueError("nodes: the deck needs at least two stations along x")
    flat = iy * stations.size + ix
    if xy.shape[0] != stations.size * lines.size or np.unique(flat).size != flat.size:
        raise ValueError(f"nodes: must form a grid (every x on every y): {xy.shape[0]} nodes on {stations.size} "
                         f"stations and {lines.size} lines (node coordinates must repeat exactly across the grid)")
    order = np.empty(flat.size, dtype=np.int64)
    order[flat] = np.arange(flat.size)
    return stations, lines, order


def _clusters(coordinate: np.ndarray):
    """Distinct values of ``coordinate`` (those within ``GRID_TOLERANCE`` are one) and each entry's index."""
    keys, inverse = np.unique(np.round(coordinate / GRID_TOLERANCE), return_inverse=True)
    values = np.bincount(inverse, coordinate) / np.bincount(inverse)
    return values, inverse


def _slopes(name: str, value, shape) -> Float[Array, "n_nodes n_modes"]:
    a = v.as_float(value)
    v.check_shape(name, a, tuple(shape))
    v.check_finite(name, a)
    return a


def _check_normalised(phi, mass_matrix, n_nodes: int) -> None:
    m = np.asarray(mass_matrix, dtype=float)
    if m.shape != (n_nodes, n_nodes):
        raise ValueError(f"mass_matrix: must have shape ({n_nodes}, {n_nodes}) (the nodes' vertical DOFs), "
                         f"got {m.shape}")
    p = np.asarray(phi)
    gram = p.T @ m @ p
    err = np.abs(gram - np.eye(gram.shape[0]))
    if err.max() > NORMALISATION_TOLERANCE:
        k = np.unravel_index(int(np.argmax(err)), err.shape)
        raise ValueError(f"shapes: not mass-normalised: (ΦᵀMΦ)[{k[0]}, {k[1]}] = {gram[k]:.6g}, expected "
                         f"{float(k[0] == k[1]):g} within {NORMALISATION_TOLERANCE:g}")
