"""Small dense linear algebra for the inside of a time step.

Written as elementwise products and sums rather than ``dot``/LAPACK calls:
under ``vmap`` a batched matrix–vector product of 4×4 matrices becomes a
loop of tiny GEMMs on CPU, while multiply-and-reduce fuses with the
surrounding elementwise work into one loop over the batch.
"""

from __future__ import annotations

import jax.numpy as jnp


def matvec(a, x):
    """``a @ x`` for a small (m, n) matrix."""
    return jnp.sum(a * x[..., None, :], axis=-1)


def solve_small(a, b):
    """Solve ``a x = b`` for a small (m, m) system by unrolled Gauss elimination.

    Used for the per-step contact system ``I + D S`` (D ≥ 0 diagonal, S
    symmetric positive semi-definite): its leading minors are ≥ 1, so no
    pivoting is needed.
    """
    m = b.shape[-1]
    if m > 8:
        return jnp.linalg.solve(a, b)
    a = [[a[..., i, j] for j in range(m)] for i in range(m)]
    b = [b[..., i] for i in range(m)]
    for p in range(m):
        for i in range(p + 1, m):
            f = a[i][p] / a[p][p]
            for j in range(p + 1, m):
                a[i][j] = a[i][j] - f * a[p][j]
            b[i] = b[i] - f * b[p]
    x = [None] * m
    for i in reversed(range(m)):
        acc = b[i]
        for j in range(i + 1, m):
            acc = acc - a[i][j] * x[j]
        x[i] = acc / a[i][i]
    return jnp.stack(x, axis=-1)
