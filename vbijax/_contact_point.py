"""The contact-point response: the tyre forces and the motion under each wheel, from the vehicle's accelerations.

A vehicle on its suspension (tyres removed) has rigid-body motions ``R``
(n_v, k): ``K_v R = 0`` and ``C_v R = 0`` (heave and pitch of a half car,
the whole car moving on undeformed springs). Projecting its equation of
motion ``M_v ÿ + C_v ẏ + K_v y = Lᵀ (P − P_s)`` onto them leaves the
accelerations alone:

    Rᵀ M_v ÿ = (L R)ᵀ (P − P_s),

the vehicle's overall force and moment balance. Where the tyres carry the
rigid-body motions one to one (k = n_axles and L R invertible: a statically
determinate vehicle, e.g. a quarter or half car), the dynamic tyre forces follow
from measured accelerations of every DOF, ``P − P_s = (L R)⁻ᵀ Rᵀ M_v ÿ``. A
full car's four tyres carry three rigid-body motions (heave, pitch, roll): its
tyre forces need the suspension's deflections too, and are refused.

The tyre's deflection change s = u_c − L y follows from its law,
``k_t s + c_t ṡ = P − P_s`` (s = (P − P_s)/k_t without tyre damping), and the
contact point, the deck's deflection plus the road under the wheel, moves with

    ü_c = L ÿ + s̈,

the contact-point response of Y. B. Yang et al. (2018, "Contact-point response
for modal identification of bridges by a moving test vehicle", *Int. J. Struct.
Stab. Dyn.* 18(5)), there for a single-DOF vehicle,
ü_c = ü_v + (m_v/k_v)·d⁴u_v/dt⁴: here for any statically determinate linear vehicle.

In the frequency domain (``e^{iωt}``) the map from the DOFs' accelerations to
the contact points' is, per frequency, the matrix

    H(ω) = L − ω² (k_t + iω c_t)⁻¹ G M_v,   G = (L R)⁻ᵀ Rᵀ,

(``contact_point_transfer``): the transfer function of ``ü_c = L ÿ + s̈``
with ``s̈ = P̈/(k_t + c_t d/dt)``. It is what lets a likelihood weight the
contact-point response by its own, coloured, noise: white noise of level σ_d
on DOF d becomes noise of cross-spectral matrix ``H diag(σ²) Hᴴ``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _validate as v
from ._vehicle import Vehicle


def _rigid_body_modes(lin) -> np.ndarray:
    """(n_v, k) an orthonormal basis of the motions that deform neither the suspension's springs nor
    its dampers (the null space of [K_v; C_v], singular values ≤ 1e-9 of the largest)."""
    stacked = np.concatenate([np.asarray(lin.stiffness, float), np.asarray(lin.damping, float)])
    _, sv, vt = np.linalg.svd(stacked)
    scale = sv.max() if sv.size and sv.max() > 0 else 1.0
    rank = int(np.sum(sv > 1e-9 * scale))
    return vt[rank:].T


def _linear(vehicle):
    """The vehicle's linear form (M, C, K, L), checked: a vbijax vehicle with DOFs and concrete matrices."""
    if not isinstance(vehicle, Vehicle):
        raise ValueError(f"vehicle: must be a vbijax vehicle, got {type(vehicle).__name__}")
    with jax.ensure_compile_time_eval():  # numbers inside a caller's jit too, where the fields are numbers
        lin = vehicle.as_linear()
    if not v.is_concrete((lin.mass, lin.stiffness, lin.damping, lin.contact_matrix)):
        raise ValueError("vehicle: the contact-point response needs the vehicle's matrices as concrete numbers "
                         "(its rigid-body motions are found from them)")
    if lin.n_dof == 0:
        raise ValueError("vehicle: a moving force has no response to recover its contact from")
    return lin


def _balance(vehicle, lin) -> tuple[np.ndarray, np.ndarray]:
    """``(G, M_v)`` with ``P − P_s = G M_v ÿ``, ``G = (L R)⁻ᵀ Rᵀ``: the vehicle's force balance, checked."""
    rigid = _rigid_body_modes(lin)
    carried = np.asarray(lin.contact_matrix, float) @ rigid  # (n_axles, k)
    n_axles = carried.shape[0]
    if rigid.shape[1] != n_axles or np.linalg.cond(carried) > 1e10:
        raise ValueError(f"vehicle: its {n_axles} tyres carry {rigid.shape[1]} rigid-body motions of the vehicle "
                         f"on its suspension; the tyre forces follow from the accelerations alone only when they "
                         f"carry them one to one (a statically determinate vehicle: a quarter or half car), "
                         f"not for a {type(vehicle).__name__}")
    return np.linalg.solve(carried.T, rigid.T), np.asarray(lin.mass, float)


def contact_point_transfer(vehicle, frequency: Float[ArrayLike, " n_f"]) -> Float[Array, "n_f n_axles n_vehicle_dof"]:
    """The contact-point response's transfer function ``H(ω)`` (module docstring), complex: m/s² of a
    contact point per unit acceleration of a DOF (m/s², or rad/s² for a rotation).

    ``frequency`` (n_f,) in Hz, ≥ 0; returns (n_f, n_axles, n_dof) in the
    vehicle's axle and DOF order: the spectrum of the contact points'
    acceleration is ``H(2πf) Â(f)`` for the DOFs' spectrum ``Â``. The exact
    (continuous-time) map; ``contact_point_acceleration`` realises it with
    second differences and the trapezoidal rule, within O((ω dt)²). Needs a
    statically determinate vehicle (``tyre_forces``).
    """
    lin = _linear(vehicle)
    f = np.asarray(frequency, float)
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError(f"frequency: must be a 1-D array of finite frequencies >= 0 (Hz), got shape {f.shape}")
    gain, mass = _balance(vehicle, lin)
    omega = 2.0 * np.pi * f
    k = np.asarray(lin.tyre_stiffness, float)
    c = np.asarray(lin.tyre_damping, float)
    through = omega[:, None] ** 2 / (k[None, :] + 1j * omega[:, None] * c[None, :])  # (n_f, n_axles)
    h = np.asarray(lin.contact_matrix, float)[None] - through[:, :, None] * (gain @ mass)[None]
    return jnp.asarray(h)


def _check_acceleration(vehicle, lin, acceleration):
    a = jnp.asarray(acceleration, float)
    n_v = lin.n_dof
    if a.ndim != 2 or a.shape[1] != n_v:
        raise ValueError(f"acceleration: must be (n_t, {n_v}), every DOF of the {type(vehicle).__name__} "
                         f"({', '.join(vehicle.dof_names)}), got shape {a.shape}")
    return a


def tyre_forces(vehicle, acceleration: Float[ArrayLike, "n_t n_vehicle_dof"]) -> Float[Array, "n_t n_axles"]:
    """Dynamic tyre forces ``P − P_s`` (N, compression positive, the static loads removed) from the
    accelerations of every DOF of a statically determinate vehicle (module docstring).

    ``acceleration`` (n_t, n_v) in the DOFs' units (m/s², rad/s²), in the
    vehicle's DOF order (``vehicle.dof_names``). A vehicle whose tyres do
    not carry its rigid-body motions one to one (a full car) is refused.
    """
    lin = _linear(vehicle)
    return _balanced_forces(vehicle, lin, _check_acceleration(vehicle, lin, acceleration))


def _balanced_forces(vehicle, lin, a: Float[Array, "n_t n_vehicle_dof"]) -> Float[Array, "n_t n_axles"]:
    """``tyre_forces`` of accelerations ``a`` already checked, with ``lin`` the vehicle's linear form."""
    gain, mass = _balance(vehicle, lin)
    return a @ jnp.asarray(gain @ mass, a.dtype).T


def _second_difference(f, dt):
    """d²f/dt² along axis 0 to second order: central inside, four-point one-sided at the ends."""
    inner = (f[2:] - 2.0 * f[1:-1] + f[:-2]) / dt**2
    first = (2.0 * f[0] - 5.0 * f[1] + 4.0 * f[2] - f[3]) / dt**2
    last = (2.0 * f[-1] - 5.0 * f[-2] + 4.0 * f[-3] - f[-4]) / dt**2
    return jnp.concatenate([first[None], inner, last[None]])


def _through_the_tyre(force_rate, k, c, dt):
    """u (n_t, n_axles) with ``k u + c u̇ = force_rate``: force_rate/k where c = 0, else the trapezoidal rule
    from u₀ = force_rate₀/k; its start error decays with the tyre's time constant c/k. ``k``, ``c``: NumPy
    arrays (n_axles,), so that the choice is made on numbers inside a caller's jit too."""
    static = force_rate / k
    if not np.any(c > 0):
        return static
    a = (c / dt - 0.5 * k) / (c / dt + 0.5 * k)
    b = 0.5 / (c / dt + 0.5 * k)

    def step(u, pair):
        u = a * u + b * (pair[0] + pair[1])
        return u, u

    _, rest = jax.lax.scan(step, static[0], (force_rate[1:], force_rate[:-1]))
    return jnp.concatenate([static[:1], rest])


def contact_point_acceleration(vehicle, acceleration: Float[ArrayLike, "n_t n_vehicle_dof"], dt: float
                               ) -> Float[Array, "n_t n_axles"]:
    """Acceleration (m/s²) of each tyre's contact point, the deck's deflection plus the road there:
    ``ü_c = L ÿ + s̈`` (module docstring), from the accelerations of every DOF sampled at ``dt`` (s).

    ``s̈`` from ``k_t s̈ + c_t s⃛ = P̈``, the tyre's law differentiated twice,
    with P̈ by second differences of the tyre forces (second order in dt; at
    least 4 samples) and, with tyre damping, the trapezoidal rule, whose
    start error decays with the tyre's time constant c_t/k_t. Needs a
    statically determinate vehicle (``tyre_forces``).
    """
    lin = _linear(vehicle)
    a = _check_acceleration(vehicle, lin, acceleration)
    v.check_positive("dt", dt)
    if a.shape[0] < 4:
        raise ValueError(f"acceleration: at least 4 samples for the second differences, got {a.shape[0]}")
    k = np.asarray(lin.tyre_stiffness, float)
    c = np.asarray(lin.tyre_damping, float)
    force_rate = _second_difference(_balanced_forces(vehicle, lin, a), float(dt))
    return a @ jnp.asarray(lin.contact_matrix, a.dtype).T + _through_the_tyre(force_rate, k, c, float(dt))
