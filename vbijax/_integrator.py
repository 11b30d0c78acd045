"""Time integrators of the Newmark family for the coupled vehicle–bridge system.

Hilber–Hughes–Taylor (1977) α-method, in the sign convention of Abaqus
(seed eq. 8.1–8.2): with ``−1/2 ≤ α ≤ 0``, ``β = (1 − α)²/4``,
``γ = 1/2 − α``, the equation of motion is enforced as

    M a₁ + (1 + α)(C v₁ + K u₁ − F₁) − α (C v₀ + K u₀ − F₀) = 0,
    u₁ = u₀ + Δt v₀ + Δt² ((1/2 − β) a₀ + β a₁),   v₁ = v₀ + Δt ((1 − γ) a₀ + γ a₁),

where F holds the tyre forces, which depend on the state. ``α = 0`` is
Newmark's method; :class:`Newmark` takes any (β, γ).

For α < 0 the acceleration variable ``a₁`` satisfies the equation of motion
at t₀ + (1 + α)Δt, not at t₁, and is only first-order accurate (Erlicher,
Bonaventura & Bursi 2002). :func:`equilibrium_acceleration` gives the
acceleration that satisfies equilibrium at t₁, ``M⁻¹(F₁ − C v₁ − K u₁)``,
from the (second-order) u₁, v₁ and F₁: second-order accurate, and equal to
``a₁`` for Newmark.

An integrator is stateless: :meth:`factorise` computes once what is constant
(the effective matrix ``A = M + (1 + α)(γΔt C + βΔt² K)``, diagonal for the
bridge in modal coordinates, a small dense inverse for the vehicles);
:meth:`init` builds the start :class:`State`; :meth:`step` advances one step
at O(n_modes·n_axles²) cost, the tyre forces solved inside the step by
:func:`~vbijax._contact.solve_axle_forces`.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import _validate as v
from ._small import matvec, rpad


class State(NamedTuple):
    """Scan carry: bridge modal (q, q̇, q̈), vehicle (y, ẏ, ÿ), tyre forces,
    generalised tyre forces on the bridge modes ``fq``, gap change and contact residual
    of the current step (the vehicle's generalised forces are ``Lᵀ(P − P_s)``)."""

    q: jax.Array
    qd: jax.Array
    qdd: jax.Array
    y: jax.Array
    yd: jax.Array
    ydd: jax.Array
    p: jax.Array
    fq: jax.Array
    gap: jax.Array
    residual: jax.Array


class Stepper(NamedTuple):
    """What :meth:`factorise` precomputes (all constant over the run).

    The vehicle's part of a step is three small products with matrices that
    fold ``A_v⁻¹`` and ``M_v⁻¹`` in (``L`` the contact matrix, ``P_s`` the
    static tyre loads): predictor ``a_y0 = G [u; w; P] + g``, correction
    ``ÿ = a_y0 + H P``, and equilibrium ``ÿ_eq = E [ẏ; y; P] + e``.
    """

    dt: jax.Array
    inv_bridge: jax.Array  # (n_modes,) 1 / A_bridge
    flex_vehicle: jax.Array  # (m, m) L A_v⁻¹ Lᵀ over the axles
    vehicle_predictor: jax.Array  # G (n_v, 2 n_v + m): A_v⁻¹ [−C_v, −K_v, −α Lᵀ]
    vehicle_predictor_load: jax.Array  # g (n_v,): −A_v⁻¹ Lᵀ P_s
    vehicle_gain: jax.Array  # H (n_v, m): (1 + α) A_v⁻¹ Lᵀ
    vehicle_equilibrium: jax.Array  # E (n_v, 2 n_v + m): M_v⁻¹ [−C_v, −K_v, Lᵀ]
    vehicle_equilibrium_load: jax.Array  # e (n_v,): −M_v⁻¹ Lᵀ P_s


class _AlphaMethod:
    """Shared HHT-α / Newmark machinery; subclasses define alpha, beta, gamma."""

    alpha: float
    beta: float
    gamma: float

    def factorise(self, system, dt) -> Stepper:
        a1 = 1.0 + self.alpha
        g, b = self.gamma * dt, self.beta * dt * dt
        inv_bridge = 1.0 / (1.0 + a1 * (g * system.bridge_damping + b * system.bridge_stiffness))
        m = system.contact_matrix.shape[0]
        if system.n_vehicle_dof:
            c, k, lt = system.vehicle_damping, system.vehicle_stiffness, system.contact_matrix.T
            av = system.vehicle_mass + a1 * (g * c + b * k)
            inv_v = jnp.linalg.inv(av)
            minv = jnp.linalg.inv(system.vehicle_mass)
            ps = system.static_load
            pred = inv_v @ jnp.concatenate([-c, -k, -self.alpha * lt], axis=1)
            equi = minv @ jnp.concatenate([-c, -k, lt], axis=1)
            return Stepper(jnp.asarray(dt), inv_bridge, system.contact_matrix @ inv_v @ lt, pred, -inv_v @ (lt @ ps),
                           a1 * inv_v @ lt, equi, -minv @ (lt @ ps))
        empty = jnp.zeros((0, m))
        return Stepper(jnp.asarray(dt), inv_bridge, jnp.zeros((m, m)), empty, jnp.zeros(0), empty, empty,
                       jnp.zeros(0))

    def init(self, system, stepper: Stepper, drive, y0) -> State:
        """State at t₀: bridge undeformed and at rest, vehicle at rest at ``y0``.

        The accelerations follow from the equation of motion at t₀, so the
        start is consistent whatever the load at t₀.
        """
        n = system.bridge_stiffness.shape[0]
        zq = jnp.zeros(n, system.bridge_stiffness.dtype)
        yd0 = jnp.zeros_like(y0)
        phi_c = system.contact_modes(drive)
        gap, gap_rate = system.gap(phi_c, drive, zq, zq, y0, yd0)
        p = system.axle_forces(gap, gap_rate)
        fq = system.bridge_forces(phi_c, p)
        qdd = fq - system.bridge_damping * zq - system.bridge_stiffness * zq
        ydd = _vehicle_equilibrium(stepper, yd0, y0, p) if system.n_vehicle_dof else y0
        return State(zq, zq, qdd, y0, yd0, ydd, p, fq, gap, jnp.zeros((), zq.dtype))

    def step(self, system, stepper: Stepper, state: State, drive) -> State:
        al, be, ga, dt = self.alpha, self.beta, self.gamma, stepper.dt
        a1 = 1.0 + al
        ks, kv = be * dt * dt, ga * dt

        def predict(u, ud, udd):
            return u + dt * ud + dt * dt * (0.5 - be) * udd, ud + dt * (1.0 - ga) * udd

        # Bridge, modal and diagonal.
        wq, cq = system.bridge_stiffness, system.bridge_damping
        qp, qdp = predict(state.q, state.qd, state.qdd)
        rhs_q = -a1 * (cq * qdp + wq * qp) - al * (state.fq - cq * state.qd - wq * state.q)
        aq0 = stepper.inv_bridge * rhs_q
        # Vehicles, small and dense; static tyre loads balance gravity.
        yp, ydp = predict(state.y, state.yd, state.ydd)
        if system.n_vehicle_dof:
            stacked = jnp.concatenate([a1 * ydp - al * state.yd, a1 * yp - al * state.y, state.p], axis=0)
            ay0 = matvec(stepper.vehicle_predictor, stacked) + rpad(stepper.vehicle_predictor_load, yp.ndim)
        else:
            ay0 = yp

        phi_c = system.contact_modes(drive)  # (n_axles, n_modes)
        gap0, rate0 = system.gap(phi_c, drive, qp + ks * aq0, qdp + kv * aq0, yp + ks * ay0, ydp + kv * ay0)
        p, gap, res = system.solve_forces(phi_c, stepper, gap0, rate0, a1 * ks, a1 * kv, state.p)
        fq = system.bridge_forces(phi_c, p)
        qdd = aq0 + a1 * stepper.inv_bridge * fq
        ydd = ay0 + matvec(stepper.vehicle_gain, p) if system.n_vehicle_dof else ay0
        return State(qp + ks * qdd, qdp + kv * qdd, qdd, yp + ks * ydd, ydp + kv * ydd, ydd, p, fq, gap, res)


def _vehicle_equilibrium(stepper: Stepper, yd, y, p):
    """``M_v⁻¹ (Lᵀ(P − P_s) − C_v ẏ − K_v y)`` in one product (axes as in the time loop)."""
    e = stepper.vehicle_equilibrium
    e = rpad(e, y.ndim + 1)
    return matvec(e, jnp.concatenate([yd, y, p], axis=0)) + rpad(stepper.vehicle_equilibrium_load, y.ndim)


def equilibrium_acceleration(system, stepper: Stepper, state: State) -> State:
    """``state`` with its bridge modal and vehicle accelerations replaced by those in equilibrium.

    ``q̈ = f_q − (α_R + β_R ω²) q̇ − ω² q`` and ``ÿ = M_v⁻¹ (Lᵀ(P − P_s) − C_v ẏ − K_v y)``
    with the tyre forces P of the same state (net of the static loads P_s,
    which balance gravity). Axes as in the time loop (batch axes last; a
    system without them serves the whole batch).
    """
    n = state.q.ndim  # the system may be shared by a batch of states: pad its trailing axes
    qdd = state.fq - rpad(system.bridge_damping, n) * state.qd - rpad(system.bridge_stiffness, n) * state.q
    if not system.n_vehicle_dof:
        return state._replace(qdd=qdd)
    return state._replace(qdd=qdd, ydd=_vehicle_equilibrium(stepper, state.yd, state.y, state.p))


@partial(jax.tree_util.register_dataclass, data_fields=[], meta_fields=["alpha"])
@dataclasses.dataclass(frozen=True)
class HHT(_AlphaMethod):
    """Hilber–Hughes–Taylor α-method; ``alpha`` in [−1/2, 0].

    Default −0.41421: Abaqus "moderate dissipation" (β = 0.5, γ = 0.91421),
    the seed's choice. Second-order accurate in displacement and velocity;
    Hilber et al. prove unconditional stability for α ∈ [−1/3, 0]. Abaqus
    accepts down to −1/2, and so does this class, but the seed's default lies
    outside the range analysed by Hilber et al. α = 0 is the trapezoidal rule.
    """

    alpha: float = -0.41421

    def __post_init__(self):
        v.check_range("HHT.alpha", self.alpha, -0.5, 0.0)

    @property
    def beta(self) -> float:
        return 0.25 * (1.0 - self.alpha) ** 2

    @property
    def gamma(self) -> float:
        return 0.5 - self.alpha


@partial(jax.tree_util.register_dataclass, data_fields=[], meta_fields=["beta", "gamma"])
@dataclasses.dataclass(frozen=True)
class Newmark(_AlphaMethod):
    """Newmark (1959) method; default average acceleration β = 1/4, γ = 1/2.

    Unconditionally stable for 2β ≥ γ ≥ 1/2; second order only for γ = 1/2.
    """

    beta: float = 0.25
    gamma: float = 0.5

    def __post_init__(self):
        v.check_range("Newmark.gamma", self.gamma, 0.5, 1.0)
        v.check_range("Newmark.beta", self.beta, 0.0, 0.5)

    alpha = 0.0
