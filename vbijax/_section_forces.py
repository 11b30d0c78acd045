"""Bending moment and shear force of a beam at stations, from its nodal displacements.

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
continuous and V takes the value just right of the node.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._beam import locate


def section_rows(beam, x: Float[ArrayLike, " n_s"]) -> tuple[Float[Array, "n_s n_dof"], Float[Array, "n_s n_dof"]]:
    """``(moment rows, shear rows)``, each (n_s, n_dof): ``M(x_s) = rows_M · d`` (N·m), ``V(x_s) = rows_V · d`` (N)
    for the beam's nodal displacements ``d`` (n_dof,) (m, rad)."""
    x = jnp.atleast_1d(jnp.asarray(x, dtype=float))
    n_el = beam.n_elements
    le = beam.length / n_el
    e, xi = locate(x, beam.length, n_el)
    ei = (beam.flexural_rigidity * beam.stiffness_factors)[e]
    curvature = jnp.stack([12.0 * xi - 6.0, le * (6.0 * xi - 4.0), 6.0 - 12.0 * xi, le * (6.0 * xi - 2.0)], axis=-1)
    third = jnp.broadcast_to(jnp.stack([12.0, 6.0 * le, -12.0, 6.0 * le]), curvature.shape)
    cols = 2 * e[:, None] + jnp.arange(4)[None, :]
    rows = jnp.arange(x.shape[0])[:, None]
    zeros = jnp.zeros((x.shape[0], beam.n_dof), curvature.dtype)
    moment = zeros.at[rows, cols].set(ei[:, None] * curvature / le**2)
    shear = zeros.at[rows, cols].set(ei[:, None] * third / le**3)
    return moment, shear


def bending_moment(beam, displacement: Float[ArrayLike, "*batch n_dof"], x: Float[ArrayLike, " n_s"]
                   ) -> Float[Array, "*batch n_s"]:
    """Bending moment (N·m, sagging positive) at stations ``x`` (m) of nodal ``displacement`` (…, n_dof)."""
    moment, _ = section_rows(beam, x)
    return jnp.asarray(displacement) @ moment.T


def shear_force(beam, displacement: Float[ArrayLike, "*batch n_dof"], x: Float[ArrayLike, " n_s"]
                ) -> Float[Array, "*batch n_s"]:
    """Shear force ``V = dM/dx`` (N) at stations ``x`` (m) of nodal ``displacement`` (…, n_dof)."""
    _, shear = section_rows(beam, x)
    return jnp.asarray(displacement) @ shear.T
