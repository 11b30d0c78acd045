"""Bending moment and shear force at stations of a beam or of a grillage's girders, from nodal displacements.

In each Euler–Bernoulli element ``e`` (length ``l_e``, rigidity ``EI_e`` with
its stiffness factor) the deflection is the cubic Hermite interpolation
``w(x) = N(ξ)·d_e`` of the element's DOFs (w₁, θ₁, w₂, θ₂), ξ = (x − x_e)/l_e,
so that (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, §5)

    M(x) = EI_e · w''(x) = EI_e · N''(ξ)·d_e / l_e²   (sagging positive: w up positive),
    V(x) = dM/dx = EI_e · N'''·d_e / l_e³              (constant in an element),

with ``l_e²·N'' = (12ξ − 6, l_e(6ξ − 4), 6 − 12ξ, l_e(6ξ − 2))`` and
``l_e³·N''' = (12, 6 l_e, −12, 6 l_e)``. With nodal loads the Hermite element
is the exact solution, so M and V are exact; a load inside an element is exact
at the nodes and first order in ``l_e`` inside it. A station on a node is read
in the element to its right (the last node: to its left), where M is
continuous and V takes the value just right of the node. A grillage's girder
element is the same element on its nodes' (w, ∂w/∂x), with the member's EI.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._beam import locate
from ._grillage import Grillage


def _hermite_rows(xi, le, ei, cols, n_dof: int):
    """``(M rows, V rows)`` (n_s, n_dof) of elements with local ξ (n_s,), length ``le``, rigidity ``ei`` (n_s,) and
    DOF columns ``cols`` (n_s, 4) in the order (w₁, w_x₁, w₂, w_x₂)."""
    curvature = jnp.stack([12.0 * xi - 6.0, le * (6.0 * xi - 4.0), 6.0 - 12.0 * xi, le * (6.0 * xi - 2.0)], axis=-1)
    third = jnp.broadcast_to(jnp.stack([12.0, 6.0 * le, -12.0, 6.0 * le]), curvature.shape)
    rows = jnp.arange(xi.shape[0])[:, None]
    zeros = jnp.zeros((xi.shape[0], n_dof), curvature.dtype)
    return (zeros.at[rows, cols].set(ei[:, None] * curvature / le**2),
            zeros.at[rows, cols].set(ei[:, None] * third / le**3))


def section_rows(beam, x: Float[ArrayLike, " n_s"]) -> tuple[Float[Array, "n_s n_dof"], Float[Array, "n_s n_dof"]]:
    """``(moment rows, shear rows)``, each (n_s, n_dof): ``M(x_s) = rows_M · d`` (N·m), ``V(x_s) = rows_V · d`` (N)
    for the beam's nodal displacements ``d`` (n_dof,) (m, rad)."""
    x = jnp.atleast_1d(jnp.asarray(x, dtype=float))
    e, xi = locate(x, beam.length, beam.n_elements)
    ei = (beam.flexural_rigidity * beam.stiffness_factors)[e]
    cols = 2 * e[:, None] + jnp.arange(4)[None, :]
    return _hermite_rows(xi, beam.length / beam.n_elements, ei, cols, beam.n_dof)


def girder_section_rows(deck, x: Float[ArrayLike, " n_s"], y: Float[ArrayLike, " n_s"]
                        ) -> tuple[Float[Array, "n_s n_dof"], Float[Array, "n_s n_dof"]]:
    """``section_rows`` of a ``Grillage``'s girders: the girder whose line is nearest ``y`` (m), at ``x`` (m).

    A girder element bends in (w, w_x) of its two nodes (``vbijax._grillage``),
    so its moment and shear are the beam's with those DOFs and its member's EI.
    """
    x = jnp.atleast_1d(jnp.asarray(x, dtype=float))
    y = jnp.atleast_1d(jnp.asarray(y, dtype=float))
    g = jnp.argmin(jnp.abs(y[:, None] - deck.girder_y[None, :]), axis=1)
    e, xi = locate(x, deck.length, deck.n_elements)
    member = g * deck.n_elements + e
    ei = (deck.flexural_rigidity * deck.stiffness_factors)[member]
    node = g * (deck.n_elements + 1) + e
    cols = jnp.stack([3 * node, 3 * node + 1, 3 * node + 3, 3 * node + 4], axis=-1)
    return _hermite_rows(xi, deck.length / deck.n_elements, ei, cols, deck.n_dof)


def rows_of(bridge, sections) -> tuple[Float[Array, "n_s n_dof"], Float[Array, "n_s n_dof"]]:
    """The section rows of a beam at stations ``sections`` (n_s,) or of a grillage at (x, y) pairs (n_s, 2)."""
    if isinstance(bridge, Grillage):
        sections = jnp.asarray(sections, dtype=float).reshape(-1, 2)
        return girder_section_rows(bridge, sections[:, 0], sections[:, 1])
    return section_rows(bridge, sections)


def bending_moment(bridge, displacement: Float[ArrayLike, "*batch n_dof"], sections) -> Float[Array, "*batch n_s"]:
    """Bending moment (N·m, sagging positive) of nodal ``displacement`` (…, n_dof) at ``sections``: stations x
    (m) of a ``Beam``, or (x, y) pairs on the girder lines of a ``Grillage`` (that girder's moment)."""
    moment, _ = rows_of(bridge, sections)
    return jnp.asarray(displacement) @ moment.T


def shear_force(bridge, displacement: Float[ArrayLike, "*batch n_dof"], sections) -> Float[Array, "*batch n_s"]:
    """Shear force ``V = dM/dx`` (N) of nodal ``displacement`` (…, n_dof) at ``sections`` (as ``bending_moment``)."""
    _, shear = rows_of(bridge, sections)
    return jnp.asarray(displacement) @ shear.T
