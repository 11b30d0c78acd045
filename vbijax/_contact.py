"""Tyre–surface contact laws and the per-step contact solve.

At each axle the tyre compression is ``δ = δ_s + s`` with ``δ_s`` the static
compression and ``s = w(x_c) + r(x_c) − L·y`` the change of the gap: beam
deflection at the contact point (Hermite interpolation) plus road elevation
minus the displacement of the top of the tyre. The tyre force ``P``
(compression positive) acts downward on the beam through the same Hermite
shape functions and upward on the vehicle.

* ``LinearContact`` — bilateral spring–damper, ``P = k δ + c δ̇``; the
  wheel is always attached (tension is possible and flagged).
* ``SmoothContact`` — unilateral, the wheel may lift off. The force is a
  softplus-smoothed ``max(k δ + c δ̇, 0)``:
  ``P = ε·softplus((k δ + c δ̇)/ε)`` with ``ε = k·ℓ`` and ``ℓ`` the smoothing
  length (m); it differs from the linear law by at most ``ε·ln 2`` at the
  kink and by ``≈ ε·exp(−δ/ℓ)`` in firm contact, and is smooth everywhere so
  that gradients exist through lift-off.
"""

from __future__ import annotations

import abc
import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _validate as v
from ._small import eye_like, matvec, solve_small


class ContactLaw(abc.ABC):
    """A tyre law ``P(δ, δ̇; k, c)`` (N, compression positive); ``linear`` tells the solver it is linear."""

    linear: bool = False

    @abc.abstractmethod
    def force(self, delta, delta_dot, k, c):
        """Tyre force (N) at compression ``delta`` (m) and rate ``delta_dot`` (m/s)."""

    @abc.abstractmethod
    def tangent(self, delta, delta_dot, k, c):
        """(∂P/∂δ, ∂P/∂δ̇)."""

    @abc.abstractmethod
    def static_compression(self, load, k):
        """Compression δ_s (m) that carries ``load`` (N) at rest."""


@partial(jax.tree_util.register_dataclass, data_fields=[], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class LinearContact(ContactLaw):
    """Bilateral linear tyre: ``P = k δ + c δ̇`` (N), always in contact."""

    linear = True

    def force(self, delta, delta_dot, k, c):
        return k * delta + c * delta_dot

    def tangent(self, delta, delta_dot, k, c):
        """(∂P/∂δ, ∂P/∂δ̇)."""
        return k + 0.0 * delta, c + 0.0 * delta_dot

    def static_compression(self, load, k):
        """Compression δ_s (m) that carries ``load`` (N) at rest."""
        return load / k


@partial(jax.tree_util.register_dataclass, data_fields=["smoothing_length"], meta_fields=["iterations"])
@dataclasses.dataclass(frozen=True)
class SmoothContact(ContactLaw):
    """Unilateral tyre with a softplus-smoothed lift-off (see module docstring).

    ``smoothing_length`` ℓ (m): width of the smoothed kink, small against the
    static tyre compression (default 0.1 mm). ``iterations``: Newton
    iterations of the per-step contact solve (fixed, so the step stays
    reverse-differentiable; the final residual is reported).
    """

    smoothing_length: Float[ArrayLike, ""] = 1e-4
    iterations: int = 8

    linear = False

    def __post_init__(self):
        v.validate_fields(self, {"smoothing_length": v.check_positive})
        v.check_int("SmoothContact.iterations", self.iterations, 1)

    def force(self, delta, delta_dot, k, c):
        eps = k * self.smoothing_length
        return eps * jax.nn.softplus((k * delta + c * delta_dot) / eps)

    def tangent(self, delta, delta_dot, k, c):
        g = jax.nn.sigmoid((k * delta + c * delta_dot) / (k * self.smoothing_length))
        return g * k, g * c

    def static_compression(self, load, k):
        # Inverse softplus, written to stay finite for load ≫ k·ℓ.
        z = load / (k * self.smoothing_length)
        return self.smoothing_length * (z + jnp.log(-jnp.expm1(-z)))


class GapResponse(NamedTuple):
    """How a step's gap change and its rate respond to the new tyre forces ``P`` (n_axles, *batch):

        s = s₀ − (κ_s S + R) P,    ṡ = ṡ₀ − (κ_v S + R/Δt) P,

    with ``S`` (n_axles, n_axles, *batch) the flexibility of the coupled
    system's kept modes and vehicles seen from the contact points, ``κ_s``,
    ``κ_v`` the integrator's scalings of it, and ``R`` the left-out modes'
    quasi-static flexibility between the contact points (the static
    correction; its backward difference enters the rate), or ``None``.
    Axes as in ``vbijax._small`` (batch axes last). Kept factored: without
    ``R`` a step scales ``S`` once, as ``(k κ_s + c κ_v) S``.
    """

    flexibility: Array
    kappa_s: ArrayLike
    kappa_v: ArrayLike
    dt: ArrayLike
    residual: Array | None = None

    def apply(self, p):
        """``((κ_s S + R) P, (κ_v S + R/Δt) P)``: what the forces ``p`` take off the gap and its rate."""
        sp = matvec(self.flexibility, p)
        ds, dv = self.kappa_s * sp, self.kappa_v * sp
        if self.residual is None:
            return ds, dv
        rp = matvec(self.residual, p)
        return ds + rp, dv + rp / self.dt

    def system(self, k, c):
        """``I + k (κ_s S + R) + c (κ_v S + R/Δt)`` (rows scaled by ``k``, ``c`` (n_axles,)): the
        Jacobian of ``P − law(δ_s + s, ṡ)`` for a law of tangents ``k``, ``c``."""
        out = eye_like(self.flexibility) + (k * self.kappa_s + c * self.kappa_v)[:, None] * self.flexibility
        if self.residual is None:
            return out
        return out + (k + c / self.dt)[:, None] * self.residual

    def take(self, rows, cols) -> "GapResponse":
        """The response of the gaps at ``rows`` to the forces at ``cols`` (NumPy index arrays)."""
        sub = np.ix_(rows, cols)
        return self._replace(flexibility=self.flexibility[sub],
                             residual=None if self.residual is None else self.residual[sub])


def solve_axle_forces(law, s0, sdot0, response: GapResponse, k, c, delta_s, guess):
    """Tyre forces ``P`` (n_axles,) that satisfy the contact law within a time step.

    Inside an implicit step the gap responds linearly to the forces,
    ``s = s0 − D_s P`` and ``ṡ = ṡ0 − D_v P`` (``response``, a
    ``GapResponse``: ``D_s = κ_s S + R``, ``D_v = κ_v S + R/Δt`` with
    ``S = Gᵀ A⁻¹ G`` the (n_axles, n_axles) flexibility of the coupled
    system seen from the contact points and ``R`` the static correction's
    quasi-static part; physical axes first, any batch axes last, as in
    ``vbijax._small``). This solves ``P = law(δ_s + s, ṡ)``: exactly in one
    linear solve for the linear law, by ``law.iterations`` Newton steps from
    ``guess`` for the smooth one. Returns ``(P, s, ṡ, residual)``.
    """
    if law.linear:
        p = solve_small(response.system(k, c), law.force(delta_s + s0, sdot0, k, c))
        ds, dv = response.apply(p)
        return p, s0 - ds, sdot0 - dv, jnp.zeros(s0.shape[1:], s0.dtype)

    def residual(p):
        ds, dv = response.apply(p)
        s, sdot = s0 - ds, sdot0 - dv
        return p - law.force(delta_s + s, sdot, k, c), s, sdot

    def newton(_, p):
        r, s, sdot = residual(p)
        tk, tc = law.tangent(delta_s + s, sdot, k, c)
        return p - solve_small(response.system(tk, tc), r)

    p = jax.lax.fori_loop(0, law.iterations, newton, guess)
    r, s, sdot = residual(p)
    scale = jnp.maximum(jnp.max(jnp.abs(p), axis=0), 1.0)
    return p, s, sdot, jnp.max(jnp.abs(r), axis=0) / scale
