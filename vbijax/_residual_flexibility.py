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

import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import cho_factor, cho_solve
from jaxtyping import Array, Float, Int

from ._beam import Beam, hermite, interpolate, locate


def residual_flexibility(beam: Beam, phi: Float[Array, "n_dof n_modes"]) -> Float[Array, "n_dof n_dof"]:
    """``R = K⁻¹ − Φ Ω⁻² Φᵀ`` (m/N) on all DOFs (zero rows and columns at constrained ones).

    ``phi``: the kept modes of ``beam`` (mass-normalised, its stiffness
    factors included). Computed as ``R = Pᵀ K⁻¹ P``
    with the projector ``P = I − M Φ Φᵀ``, which removes the kept modes' part
    of a load before the solve (Craig & Kurdila 2006): the difference
    ``K⁻¹ − Φ Ω⁻² Φᵀ`` cancels the first modes' large terms and loses about
    cond(K)·ε of ``K⁻¹`` (1e-9 of it for the verification beam), this form
    about as much of ``R`` only (``KΦΩ⁻² = MΦ``: the frequencies are not
    needed). A beam that is a mechanism has no
    ``K⁻¹`` (``vbijax.Beam`` refuses to build one).
    """
    free = beam.free_dofs
    k = beam.stiffness_matrix()[np.ix_(free, free)]
    m = beam.mass_matrix()[np.ix_(free, free)]
    phi_free = phi[free]
    projector = jnp.eye(free.size, dtype=k.dtype) - m @ phi_free @ phi_free.T
    r = projector.T @ cho_solve(cho_factor(k, lower=True), projector)
    return jnp.zeros((beam.n_dof, beam.n_dof), k.dtype).at[np.ix_(free, free)].set(0.5 * (r + r.T))


def at_contacts(residual: Float[Array, "n_dof n_dof"], element: Int[Array, "n_t n_axles"],
                shape: Float[Array, "n_t n_axles 4"]) -> Float[Array, "n_t n_axles n_axles"]:
    """``R(x_a, x_b)`` between every pair of contact points at every time (m/N).

    ``element``/``shape``: each contact point's element and its Hermite
    shape functions, zero for a point off the span (as the time loop's drive
    holds them). A gather of 4×4 blocks, done once for the whole run
    outside the time loop.
    """
    idx = 2 * element[..., None] + jnp.arange(4)  # (n_t, m, 4)
    blocks = residual[idx[:, :, :, None, None], idx[:, None, None, :, :]]  # (n_t, m, 4, m, 4)
    return jnp.einsum("tai,taibj,tbj->tab", shape, blocks, shape)


def residual_deflection(residual: Float[Array, "n_dof n_dof"], points: Float[Array, " n_points"],
                        axle_position: Float[Array, "n_t n_axles"], force: Float[Array, "n_t n_axles"],
                        length: Float[Array, ""], n_elements: int) -> Float[Array, "n_t n_points"]:
    """The left-out modes' quasi-static deflection ``−Σ_a R(x, x_a(t)) P_a(t)`` (m) at ``points`` (m).

    ``axle_position`` (m) and ``force`` (N, compression positive, static
    part included) as ``Result`` holds them; axles off the span load nothing.
    """
    at_points = interpolate(residual, points, length, n_elements)  # (n_p, n_dof)
    elem, xi = locate(axle_position, length, n_elements)
    on = (axle_position >= 0.0) & (axle_position <= length)
    shape = hermite(xi, length / n_elements) * on[..., None]  # (n_t, m, 4)
    rows = at_points[:, 2 * elem[..., None] + jnp.arange(4)]  # (n_p, n_t, m, 4)
    return -jnp.einsum("pnai,nai,na->np", rows, shape, force)
