"""Static correction of a truncated modal basis: the residual flexibility of the modes left out.

The beam's static flexibility splits over its modes (mass-normalised,
``Φᵀ M Φ = I``, ``Φᵀ K Φ = Ω²``) as ``K⁻¹ = Φ Ω⁻² Φᵀ``. Keeping the first n
modes leaves the residual flexibility of the others,

    R = K⁻¹ − Φ_n Ω_n⁻² Φ_nᵀ = Σ_{k>n} φ_k φ_kᵀ / ω_k²,

symmetric and positive semi-definite. Those modes lie far above the loading's
frequencies, so they respond quasi-statically: the deflection under the tyre
forces ``P_a`` (down positive) at the contact points ``x_a`` is

    w(x, t) = Σ_{k≤n} φ_k(x) q_k(t) − Σ_a R(x, x_a(t)) P_a(t),

the mode-acceleration (static-correction) method (Craig & Kurdila,
*Fundamentals of Structural Dynamics*, 2006, the mode-acceleration method;
Dickens, Nakagawa & Wittbrodt 1997). With it a truncated basis gives the
exact static deflection at the contact points and at any output point;
``R(x, y) = N(x)ᵀ R N(y)`` with the Hermite shape functions N of the elements
holding x and y.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._beam import Beam, _element_mass, _mul_node_blocks, _node_blocks, _solve_node_blocks, hermite, interpolate, locate
from ._small import rpad


def residual_flexibility(beam: Beam, phi: Float[Array, "n_dof n_modes"]) -> Float[Array, "n_dof n_dof"]:
    """``R = K⁻¹ − Φ Ω⁻² Φᵀ`` (m/N) on all DOFs (zero rows and columns at constrained ones).

    ``phi``: the kept modes of ``beam`` (mass-normalised, its stiffness
    factors included). Computed as ``R = K⁻¹ P`` (= ``Pᵀ K⁻¹ P``) with the
    projector ``P = I − M Φ Φᵀ``, which removes the kept modes' part of a
    load before the solve (Craig & Kurdila 2006): the difference ``K⁻¹ − Φ Ω⁻² Φᵀ``
    cancels the first modes' large terms and loses about cond(K)·ε of
    ``K⁻¹`` (1e-9 of it for the verification beam), this form about as much
    of ``R`` only (``KΦΩ⁻² = MΦ``: the frequencies are not needed). ``K`` and
    ``M`` couple neighbouring nodes only, so the solve is block-tridiagonal,
    O(n_dof²) (a dense Cholesky solve is O(n_dof³) and measured 3× slower);
    forming P costs n_dof²·n_modes. A beam that is a mechanism
    has no ``K⁻¹`` (``vbijax.Beam`` refuses to build one).
    """
    free = np.zeros(beam.n_dof)
    free[beam.free_dofs] = 1.0
    shape = (beam.n_elements + 1, 2, beam.n_dof)
    stiffness = _node_blocks(beam._element_stiffnesses(), free)
    mass = _node_blocks(_element_mass(beam.mass_per_length, beam.element_length), np.ones(beam.n_dof))

    def times_mass(x):
        return _mul_node_blocks(*mass, x.reshape(shape[:2] + x.shape[1:])).reshape(x.shape)

    projector = jnp.diag(jnp.asarray(free, phi.dtype)) - (times_mass(phi) * free[:, None]) @ phi.T
    x = _solve_node_blocks(*stiffness, projector.reshape(shape)).reshape(beam.n_dof, beam.n_dof) * free[:, None]
    # Pᵀ X = X − Φ Φᵀ M X, and Φᵀ M K⁻¹ P = Ω⁻² Φᵀ P = 0: the left projection removes round-off only,
    # no more than the solve's own error (cond(K)·ε of R), so it is left out; symmetry is restored.
    return 0.5 * (x + x.T)


def at_contacts(table: Float[Array, "n n *batch"], start: Int[Array, " n_axles *batch"],
                shape: Float[Array, "n_axles k *batch"]) -> Float[Array, "n_axles n_axles *batch"]:
    """``R(x_a, x_b)`` between every pair of contact points at one time step (m/N).

    Axes as in the time loop (``vbijax._small``: batch axes last). Contact
    point a reads the k consecutive rows and columns of ``table`` from
    ``start[a]`` with the weights ``shape[a]`` (zero for a point off the
    span): on a beam R itself, k = 4 from ``2·element`` (its element's DOFs,
    Hermite shape functions); on a deck the tracks' ``L R Lᵀ``, k = 4
    (``vbijax._deck_model.on_tracks``). Starts shared by the batch,
    ``(n_axles,)``: one k × k slice of the table per pair; one per scenario:
    a gather of the same k² entries per pair. O(k²·n_axles²) per step.
    """
    m, k = shape.shape[:2]
    batch = table.shape[2:]
    if start.ndim == 1:
        # One reduction per pair, stacked after: a stack of the slices inside the reduction's fused
        # loop selects among the m² slices at every entry it reads.
        zero = jnp.zeros((), start.dtype)
        sa = rpad(shape, 2 + len(batch))  # (m, k, *batch or ones)
        pairs = [[jnp.sum(sa[a][:, None] * sa[b][None, :] * jax.lax.dynamic_slice(
            table, (start[a], start[b]) + (zero,) * len(batch), (k, k) + batch), axis=(0, 1))
            for b in range(m)] for a in range(m)]
        return jnp.stack([jnp.stack(row) for row in pairs])
    n = table.shape[0]
    idx = start[:, None] + jnp.arange(k).reshape((1, k) + (1,) * (start.ndim - 1))  # (m, k, *batch)
    flat_idx = idx[:, None, :, None] * n + idx[None, :, None, :]  # (m, m, k, k, *batch)
    full = jnp.broadcast_shapes(batch, flat_idx.shape[4:])
    flat = jnp.broadcast_to(table, table.shape[:2] + full).reshape((n * n,) + full)
    index = jnp.broadcast_to(flat_idx, flat_idx.shape[:4] + full).reshape((-1,) + full)
    blocks = jnp.take_along_axis(flat, index, axis=0).reshape((m, m, k, k) + full)
    sa = rpad(shape, blocks.ndim - 2)  # (m, k, *batch)
    left = jnp.sum(sa[:, None, :, None] * blocks, axis=2)  # (m, m, k, *batch): Σ_i N_a,i R_ij
    return jnp.sum(left * sa[None, :, :], axis=2)


def residual_deflection(residual: Float[Array, "n_dof n_dof"], points: Float[Array, " n_points"],
                        axle_position: Float[Array, "n_t n_axles"], force: Float[Array, "n_t n_axles"],
                        length: Float[Array, ""], n_elements: int) -> Float[Array, "n_t n_points"]:
    """The left-out modes' quasi-static deflection ``−Σ_a R(x, x_a(t)) P_a(t)`` (m) at ``points`` (m).

    ``axle_position`` (m) and ``force`` (N, compression positive, static
    part included) as ``Result`` holds them; axles off the span load nothing.
    """
    return residual_response(interpolate(residual, points, length, n_elements), axle_position, force, length,
                             n_elements)


def residual_response(at_points: Float[Array, "n_p n_dof"], axle_position: Float[Array, "n_t n_axles"],
                      force: Float[Array, "n_t n_axles"], length: Float[Array, ""], n_elements: int
                      ) -> Float[Array, "n_t n_p"]:
    """``−Σ_a r(x_a(t)) P_a(t)`` for rows ``at_points`` of any linear output of the left-out modes'
    flexibility (a deflection, a bending moment: ``(n_p, n_dof)``, per unit nodal load)."""
    elem, xi = locate(axle_position, length, n_elements)
    on = (axle_position >= 0.0) & (axle_position <= length)
    shape = hermite(xi, length / n_elements) * on[..., None]  # (n_t, m, 4)
    rows = at_points[:, 2 * elem[..., None] + jnp.arange(4)]  # (n_p, n_t, m, 4)
    return -jnp.einsum("pnai,nai,na->np", rows, shape, force)
