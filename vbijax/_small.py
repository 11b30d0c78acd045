"""Small dense linear algebra for the inside of a time step.

Convention of the time loop: physical axes lead and any batch axes trail,
e.g. a matrix is ``(m, n, *batch)`` and a vector ``(n, *batch)``. A single
crossing has no batch axes; a sweep moves its scenario axis last, so that
every operation of a step is an elementwise loop over the scenarios, which
vectorises on CPU whatever the (small) physical sizes. (Under ``vmap`` the
batch axis is added in front instead; the same code stays correct.)

Products are written as elementwise products and sums rather than
``dot``/LAPACK calls: a batched product of 4×4 matrices becomes a loop of
tiny GEMMs on CPU, while multiply-and-reduce fuses with the surrounding
elementwise work.
"""

from __future__ import annotations

import jax.numpy as jnp


def rpad(a, ndim):
    """``a`` with trailing singleton axes up to ``ndim`` (shared data against batched data)."""
    a = jnp.asarray(a)
    return a.reshape(a.shape + (1,) * (ndim - a.ndim))


def matvec(a, x):
    """``a @ x`` for a small ``(m, n, *batch)`` matrix and an ``(n, *batch)`` vector."""
    return jnp.sum(a * x[None], axis=1)


def transpose(a):
    """Swap the two matrix axes of ``(m, n, *batch)``."""
    return jnp.swapaxes(a, 0, 1)


def eye_like(a):
    """Identity matching the square ``(m, m, *batch)`` matrix ``a``."""
    return rpad(jnp.eye(a.shape[0], dtype=a.dtype), a.ndim)


def solve_small(a, b):
    """Solve ``a x = b`` for a small ``(m, m, *batch)`` system by unrolled Gauss elimination.

    Used for the per-step contact system ``I + D S`` (D ≥ 0 diagonal, S
    symmetric positive semi-definite): its leading minors are ≥ 1, so no
    pivoting is needed.
    """
    m = b.shape[0]
    if m == 2:  # Cramer's rule: one fused loop (the usual tandem axle pair)
        r = 1.0 / (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])
        # Scaled per row, not the stack divided: the latter's reverse pass sums over the stacked axis.
        return jnp.stack([(a[1, 1] * b[0] - a[0, 1] * b[1]) * r, (a[0, 0] * b[1] - a[1, 0] * b[0]) * r], axis=0)
    if m > 8:
        x = jnp.linalg.solve(jnp.moveaxis(a, (0, 1), (-2, -1)), jnp.moveaxis(b, 0, -1)[..., None])
        return jnp.moveaxis(x[..., 0], -1, 0)
    a = [[a[i, j] for j in range(m)] for i in range(m)]
    b = [b[i] for i in range(m)]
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
    return jnp.stack(x, axis=0)
