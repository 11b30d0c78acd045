"""A grillage's stiffness and mass as block-tridiagonal matrices over its stations.

Ordered station by station, the ``b = 3·n_girders`` DOFs of the nodes at
station i form block i. A girder member joins stations i and i + 1, a
transverse member two nodes of one station, so the assembled matrices couple a
station only with its neighbours: block tridiagonal, with diagonal blocks
``D_i`` (n_x, b, b) and blocks ``E_i`` (n_x − 1, b, b) coupling station i to
i + 1 (the lower ones are their transposes). A symmetric positive definite
system is solved by block elimination (Golub & Van Loan 2013, *Matrix
Computations*, §4.5.1):

    S_0 = D_0,  S_i = D_i − E_{i−1}ᵀ S_{i−1}⁻¹ E_{i−1},
    z_i = r_i − E_{i−1}ᵀ S_{i−1}⁻¹ z_{i−1},  x_i = S_i⁻¹ (z_i − E_i x_{i+1}),

whose Schur complements S_i are SPD, so no pivoting is needed. It costs
``O(n_x b² (b + k))`` for k right-hand sides, against ``O(n_dof³)`` for a
dense factorisation: for the 5-girder deck of the benchmarks (31 stations,
b = 15, 455 free DOFs) about a hundredth. (A beam's 2 × 2 node blocks have
their own elementwise version in ``vbijax._beam``.)
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int


class StationBlocks(NamedTuple):
    """A symmetric block-tridiagonal matrix: ``diag`` (n_x, b, b) and ``upper`` (n_x − 1, b, b)."""

    diag: Float[Array, "n_x b b"]
    upper: Float[Array, "n_x1 b b"]


def station_order(n_girders: int, n_stations: int) -> Int[np.ndarray, "n_x b"]:
    """Global DOF of slot ``3j + d`` of station i: ``3·(j·n_x + i) + d`` (``vbijax._grillage``'s numbering)."""
    i, j, d = np.meshgrid(np.arange(n_stations), np.arange(n_girders), np.arange(3), indexing="ij")
    return (3 * (j * n_stations + i) + d).reshape(n_stations, 3 * n_girders)


def _entry_index(member_dofs: Int[np.ndarray, "n_m 6"], order: Int[np.ndarray, "n_x b"]) -> np.ndarray:
    """Where each member matrix entry (n_m, 6, 6) lands in the flat ``(diag, upper)`` storage; the
    entries below the diagonal blocks (held by symmetry in ``upper``) get an index past the end."""
    n_x, b = order.shape
    station = np.empty(order.size, np.int64)
    slot = np.empty(order.size, np.int64)
    station[order.ravel()] = np.repeat(np.arange(n_x), b)
    slot[order.ravel()] = np.tile(np.arange(b), n_x)
    sr, sc = station[member_dofs][:, :, None], station[member_dofs][:, None, :]
    inner = slot[member_dofs][:, :, None] * b + slot[member_dofs][:, None, :]
    if np.any(np.abs(sr - sc) > 1):
        raise ValueError("members must join nodes of one station or of neighbouring stations")
    past = (2 * n_x - 1) * b * b
    return np.where(sr == sc, sr * b * b + inner, np.where(sc == sr + 1, (n_x + sr) * b * b + inner, past))


def assemble(member_matrices: Float[Array, "n_m 6 6"], member_dofs: Int[np.ndarray, "n_m 6"],
             order: Int[np.ndarray, "n_x b"]) -> StationBlocks:
    """The assembled matrix of symmetric member matrices as station blocks."""
    n_x, b = order.shape
    index = _entry_index(member_dofs, order)
    flat = jnp.zeros((2 * n_x - 1) * b * b, member_matrices.dtype).at[index.ravel()].add(
        member_matrices.reshape(-1), mode="drop")
    return StationBlocks(flat[:n_x * b * b].reshape(n_x, b, b), flat[n_x * b * b:].reshape(n_x - 1, b, b))


def constrain(blocks: StationBlocks, free: Float[np.ndarray, "n_x b"]) -> StationBlocks:
    """Rows and columns of the constrained DOFs (``free`` 0) replaced by the identity's."""
    f = jnp.asarray(free, blocks.diag.dtype)
    diag = blocks.diag * f[:, :, None] * f[:, None, :] + jax.vmap(jnp.diag)(1.0 - f)
    return StationBlocks(diag, blocks.upper * f[:-1, :, None] * f[1:, None, :])


def multiply(blocks: StationBlocks, x: Float[Array, "n_x b k"]) -> Float[Array, "n_x b k"]:
    """The block-tridiagonal matrix times ``x``."""
    out = blocks.diag @ x
    out = out.at[:-1].add(blocks.upper @ x[1:])
    return out.at[1:].add(jnp.swapaxes(blocks.upper, -1, -2) @ x[:-1])


def solve(blocks: StationBlocks, rhs: Float[Array, "n_x b k"]) -> Float[Array, "n_x b k"]:
    """``x`` with ``A x = rhs`` for SPD ``A`` given as station blocks, by block elimination (module docstring)."""
    lower = jnp.swapaxes(blocks.upper, -1, -2)  # E_{i−1}ᵀ, block (i, i − 1) for i ≥ 1

    def forward(carry, blk):
        s_inv, z = carry
        d, lo, r = blk
        g = lo @ s_inv
        s_inv_i = jnp.linalg.inv(d - g @ jnp.swapaxes(lo, -1, -2))
        z_i = r - g @ z
        return (s_inv_i, z_i), (s_inv_i, z_i)

    s0 = jnp.linalg.inv(blocks.diag[0])
    _, (s_inv, z) = jax.lax.scan(forward, (s0, rhs[0]), (blocks.diag[1:], lower, rhs[1:]))
    s_inv = jnp.concatenate([s0[None], s_inv])
    z = jnp.concatenate([rhs[:1], z])

    def backward(x_next, blk):
        s_i, z_i, e_i = blk
        x_i = s_i @ (z_i - e_i @ x_next)
        return x_i, x_i

    x_last = s_inv[-1] @ z[-1]
    _, x = jax.lax.scan(backward, x_last, (s_inv[:-1], z[:-1], blocks.upper), reverse=True)
    return jnp.concatenate([x, x_last[None]])


def least_schur_eigenvalue(diag: Float[np.ndarray, "n_x b b"], upper: Float[np.ndarray, "n_x1 b b"]) -> float:
    """The least eigenvalue of the Schur complements of a symmetric block-tridiagonal matrix
    (``StationBlocks``' storage), scaled to unit diagonal, in NumPy.

    Block elimination ``S_i = D_i − E_{i−1}ᵀ S_{i−1}⁻¹ E_{i−1}`` (Golub & Van Loan 2013, §4.5.1); the
    matrix's determinant is the product of theirs, and an S_i's eigenvalues are no less than the
    matrix's (S_i⁻¹ is a diagonal block of the inverse of a leading principal submatrix: Cauchy
    interlacing), so the value is small iff the matrix is singular to within it. The scaling makes it
    free of the DOFs' units (N/m against N·m/rad). It returns −inf where a complement is singular to
    round-off.
    """
    scale = 1.0 / np.sqrt(np.maximum(np.diagonal(diag, axis1=1, axis2=2), np.finfo(float).tiny))  # (n_x, b)
    least = np.inf
    s_prev = None
    for i in range(diag.shape[0]):
        s_i = scale[i][:, None] * diag[i] * scale[i][None, :]
        if i:
            e = scale[i - 1][:, None] * upper[i - 1] * scale[i][None, :]
            try:
                s_i = s_i - e.T @ np.linalg.solve(s_prev, e)
            except np.linalg.LinAlgError:
                return -np.inf
        least = min(least, float(np.linalg.eigvalsh(0.5 * (s_i + s_i.T))[0]))
        if least <= 0.0:
            return least
        s_prev = s_i
    return least


def from_stations(x: Float[Array, "n_x b k"], order: Int[np.ndarray, "n_x b"]) -> Float[Array, "n_dof k"]:
    """Station blocks → rows of global DOF order (``order`` is a permutation of all DOFs)."""
    return x.reshape((-1,) + x.shape[2:])[np.argsort(order.ravel())]
