"""The coupled vehicle–bridge simulation: one ``lax.scan`` over time steps.

The bridge is integrated in its modal coordinates ``u = Φ q`` (all modes by
default, then exactly equivalent to the finite-element system because the
Newmark family commutes with a constant change of coordinates). Rayleigh
damping is diagonal in those coordinates, so the bridge part of the
effective matrix is diagonal; the vehicles add a small dense block; the tyres
couple the two through rank-n_axles terms, solved per step in an
(n_axles × n_axles) system. A step costs O(n_modes·n_axles²).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from . import _deck_model as deck_model
from . import _validate as v
from ._batching import split_leading, vmap_batch_last, vmap_in_chunks
from ._beam import Beam, hermite, interpolate, locate, undamaged_eigen
from ._xla_flags import small_loops
from ._contact import ContactLaw, GapResponse, LinearContact, solve_axle_forces
from ._integrator import HHT, Integrator, equilibrium_acceleration
from ._modal_basis import resolve_n_modes
from ._residual_flexibility import at_contacts, residual_deflection, residual_flexibility, residual_response
from ._road import Profile
from ._saveat import SaveAt, select_channels
from ._section_forces import rows_of
from ._small import matvec, rpad
from ._two_track import TwoTrackRoad
from ._step_buckets import is_eager, run_length, signature, trim_steps
from ._vehicle import MovingForce, MovingVehicle, Vehicle, exit_time, step_count


def _block_diag(mats):
    n = sum(m.shape[0] for m in mats)
    out = jnp.zeros((n, n))
    i = 0
    for m in mats:
        k = m.shape[0]
        out = out.at[i:i + k, i:i + k].set(m)
        i += k
    return out


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["bridge_stiffness", "bridge_damping", "mode_shapes", "length", "vehicle_mass", "vehicle_damping",
                 "vehicle_stiffness", "contact_matrix", "tyre_stiffness", "tyre_damping", "static_load",
                 "static_compression", "law", "residual_flexibility", "track_shapes", "track_residual",
                 "track_flexibility"],
    meta_fields=["n_elements", "solved", "forced"],
)
@dataclasses.dataclass(frozen=True)
class CoupledSystem:
    """Bridge (modal) + vehicles (physical DOFs) + tyres: what the integrator steps.

    Bridge: ``bridge_stiffness`` ω² and ``bridge_damping`` α_R + β_R ω²
    (n_modes,), mass-normalised ``mode_shapes`` (n_dof, n_modes). Vehicles:
    block-diagonal (n_v, n_v) matrices and ``contact_matrix`` (n_axles, n_v).
    Tyres per axle: stiffness, damping, static load P_s and compression δ_s.
    ``solved``/``forced``: axles whose force follows the contact law, and
    prescribed moving forces. ``residual_flexibility`` (n_dof, n_dof) m/N:
    that of the modes left out of a truncated basis, for the static
    correction (``vbijax._residual_flexibility``), or ``None``. On a deck the
    step reads both on the wheels' tracks (``vbijax._deck_model.on_tracks``):
    ``track_shapes`` ``L Φ`` (n_L, n_modes) and ``track_flexibility``
    ``L R Lᵀ`` (n_L, n_L) or ``None``, and the outputs read ``track_residual``
    ``R Lᵀ`` (n_dof, n_L); on a beam all three are ``None``.
    """

    bridge_stiffness: jax.Array
    bridge_damping: jax.Array
    mode_shapes: jax.Array
    length: jax.Array
    vehicle_mass: jax.Array
    vehicle_damping: jax.Array
    vehicle_stiffness: jax.Array
    contact_matrix: jax.Array
    tyre_stiffness: jax.Array
    tyre_damping: jax.Array
    static_load: jax.Array
    static_compression: jax.Array
    law: object
    n_elements: int
    solved: tuple
    forced: tuple
    residual_flexibility: jax.Array | None = None
    track_shapes: jax.Array | None = None
    track_residual: jax.Array | None = None
    track_flexibility: jax.Array | None = None

    @property
    def corrected(self) -> bool:
        """The static correction is on: the step has the left-out modes' flexibility (a beam's R, a
        deck's tracks' ``L R Lᵀ``)."""
        return self.residual_flexibility is not None or self.track_flexibility is not None

    @property
    def n_vehicle_dof(self) -> int:
        return int(self.vehicle_mass.shape[0])

    def contact_modes(self, drive):
        """(n_axles, n_modes, *batch): mode-shape values at each contact point (zero off the span).

        Arrays follow ``vbijax._small`` (batch axes last). Contact point a
        reads k consecutive rows of a table from ``start[a]`` with weights
        ``shape[a]`` (``_loop_rule``): a beam's Φ from its element's first
        DOF, a deck's tracks' ``L Φ``. The starts are either shared by the
        batch, ``(n_axles,)``, or one per scenario, ``(n_axles, *batch)``.
        """
        table, start, shape = self._loop_rule(drive, self.mode_shapes, self.track_shapes)
        k = shape.shape[1]
        idx = start[:, None] + jnp.arange(k).reshape((1, k) + (1,) * (start.ndim - 1))  # (m, k, *batch?)
        if idx.ndim == 2 and small_loops():
            # The k rows are consecutive: one slice per axle (m, k, n, *batch). Its transpose is a
            # slice update, where a gather's is a scatter, which keeps the reverse loop out of the
            # single-kernel compilation (vbijax._xla_flags). On the thunk runtime the gather below
            # is the faster.
            rows = jnp.stack([jax.lax.dynamic_slice_in_dim(table, start[a], k, axis=0)
                              for a in range(start.shape[0])])
        elif idx.ndim == 2:
            rows = table[idx]  # (m, k, n, *batch): whole slabs when shared
        else:
            # Tables shared by the batch (a trailing axis of 1) are spread over it for the gather.
            table = jnp.broadcast_to(table, table.shape[:2] + jnp.broadcast_shapes(table.shape[2:], idx.shape[2:]))
            flat = idx.reshape((-1, 1) + idx.shape[2:])
            rows = jnp.take_along_axis(table, flat, axis=0).reshape(idx.shape[:2] + table.shape[1:])
        return jnp.sum(rpad(shape[:, :, None], rows.ndim) * rows, axis=1)

    @staticmethod
    def _loop_rule(drive, beam_table, track_table):
        """(table, start (m, *batch?), weights (m, k, *batch?)) that the step reads at the contact
        points: a beam's table from ``2·element`` with the Hermite weights (k = 4); a deck's tracks'
        table from the line rule's start (k = 4, ``vbijax._deck_model.line_rule``)."""
        if "line_start" in drive:
            return track_table, drive["line_start"], drive["line_shape"]
        return beam_table, 2 * drive["element"], drive["shape"]

    def predicted_gap(self, phi_c, drive, inv_bridge, bridge, vehicle):
        """Gap change s = w + r − L y at each axle and its rate, for bridge modal
        ``bridge = [q; q̇]`` (2, n_modes, *batch) and vehicle ``vehicle = [y; ẏ]``
        (2, n_v, *batch), with the bridge's flexibility at the contact points
        ``S_b = Φ_c diag(inv_bridge) Φ_cᵀ`` (n_axles, n_axles, *batch).

        One projection onto the contact modes gives all three (a step's
        per-operation cost on CPU exceeds its arithmetic at these sizes).
        """
        flex = inv_bridge[None] * phi_c
        batch = jnp.broadcast_shapes(bridge.shape[2:], flex.shape[2:])  # either may be shared by the batch
        w = jnp.concatenate([jnp.broadcast_to(a, a.shape[:2] + batch) for a in (bridge, flex)], axis=0)  # (2 + m, n, *batch)
        proj = jnp.sum(phi_c[:, None] * w[None], axis=2)  # (m, 2 + m, *batch)
        veh = jnp.sum(self.contact_matrix[:, None] * vehicle[None], axis=2)  # (m, 2, *batch)
        nd = vehicle.ndim - 1
        return (rpad(drive["road"], nd) + proj[:, 0] - veh[:, 0], rpad(drive["road_rate"], nd) + proj[:, 1] - veh[:, 1],
                proj[:, 2:])

    def axle_forces(self, gap, rate):
        p = self.law.force(self.static_compression + gap, rate, self.tyre_stiffness, self.tyre_damping)
        return p.at[np.asarray(self.forced, int)].set(self.static_load[np.asarray(self.forced, int)])

    def bridge_forces(self, phi_c, p):
        """Generalised tyre forces on the bridge modes, ``−Σ_axles φ(x_c) P`` (total, static part included)."""
        return jnp.sum(phi_c * (-p)[:, None], axis=0)  # negated inside the reduction, not after it

    def gap_response(self, s_bridge, stepper, r_c, kappa_s, kappa_v) -> GapResponse:
        """How the step's gap and its rate respond to the new tyre forces (``GapResponse``):
        ``S`` the flexibility of the bridge modes and the vehicles at the contact points,
        scaled by ``κ_s``/``κ_v``. With the static correction (``r_c``, the left-out modes'
        flexibility between the contact points, else ``None``) those modes add their
        quasi-static deflection ``−R_c P`` at the new time, and its backward difference to the
        rate.
        """
        s = s_bridge + stepper.flex_vehicle if self.n_vehicle_dof else s_bridge
        return GapResponse(s, kappa_s, kappa_v, stepper.dt, None if r_c is None else rpad(r_c, s.ndim))

    def residual_at_contacts(self, drive):
        """The left-out modes' flexibility between the step's contact points (n_axles, n_axles,
        *batch), or ``None`` without the static correction."""
        if not self.corrected:
            return None
        return at_contacts(*self._loop_rule(drive, self.residual_flexibility, self.track_flexibility))

    def solve_forces(self, response: GapResponse, gap0, rate0, guess):
        """Tyre forces of the step; ``gap0``/``rate0`` are those with P = 0 added, ``response``
        their response to the forces (``gap_response``)."""
        solved, forced = np.asarray(self.solved, int), np.asarray(self.forced, int)
        if not forced.size:
            # Every axle follows the contact law: no index gathers or scatters in the step.
            p, gap, _, res = solve_axle_forces(
                self.law, gap0, rate0, response, self.tyre_stiffness, self.tyre_damping,
                self.static_compression, guess)
            return p, gap, res
        p = self.static_load
        pf = self.static_load[forced]
        every = np.arange(gap0.shape[0])
        ds, dv = response.take(every, forced).apply(pf)
        gap0, rate0 = gap0 - ds, rate0 - dv
        if not solved.size:
            return p, gap0, jnp.zeros(gap0.shape[1:], gap0.dtype)
        ps, gs, _, res = solve_axle_forces(
            self.law, gap0[solved], rate0[solved], response.take(solved, solved),
            self.tyre_stiffness[solved], self.tyre_damping[solved], self.static_compression[solved], guess[solved],
        )
        p = p.at[solved].set(ps)
        gap = (gap0 - response.take(every, solved).apply(ps)[0]).at[solved].set(gs)
        return p, gap, res


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["t", "axle_position", "vehicle_displacement", "vehicle_velocity", "vehicle_acceleration",
                 "contact_force", "contact_displacement", "road_elevation", "modal_displacement",
                 "modal_velocity", "modal_acceleration", "modal_stiffness", "mode_shapes", "length", "static_load",
                 "contact_residual", "points", "bridge_displacement_at_points", "bridge_velocity_at_points",
                 "bridge_acceleration_at_points", "residual_flexibility", "sections", "bending_moment",
                 "shear_force"],
    meta_fields=["n_elements", "dof_names"],
)
@dataclasses.dataclass(frozen=True)
class Result:
    """Time histories of one simulated event (SI, up positive).

    ``t`` (n_t,) s; ``axle_position`` (n_t, n_axles) m; vehicle
    ``*_displacement/_velocity/_acceleration`` (n_t, n_vehicle_dofs) from
    static equilibrium, absolute, gravity excluded (rotations in rad);
    ``contact_force`` (n_t, n_axles) N, compression positive, static part
    included; ``contact_displacement`` (n_t, n_axles) m, beam deflection plus
    road elevation at each contact point; ``modal_*`` (n_t, n_modes) bridge
    modal coordinates with ``mode_shapes`` (n_dof, n_modes) and
    ``modal_stiffness`` ω² (n_modes,) 1/s²;
    ``contact_residual`` (n_t,) relative residual of the contact solve;
    ``points`` (n_p,) m (a deck's: (n_p, 2) (x, y) pairs), the ``SaveAt.bridge_points`` of the run (as
    given, float64), and
    ``bridge_{displacement,velocity,acceleration}_at_points`` (n_t, n_p)
    the beam's response there (as ``bridge_displacement`` etc. give it,
    computed inside the time loop; ``None`` in a result built without them).
    Accelerations are in equilibrium at each output time unless
    ``SaveAt(acceleration="algorithmic")``.
    ``residual_flexibility`` (n_dof, n_dof) m/N: that of the modes left out
    when the run used the static correction, else ``None``; displacements
    (at the contacts, at ``points`` and from ``bridge_displacement``)
    include their quasi-static part, velocities and accelerations are the
    kept modes'. ``sections`` (n_s,) m (a grillage's: (n_s, 2) pairs), the ``SaveAt.sections`` of the run,
    and ``bending_moment`` (N·m, sagging positive) and ``shear_force``
    (N, dM/dx) there, (n_t, n_s), computed inside the time loop with the
    left-out modes' quasi-static part under the static correction
    (``vbijax._section_forces``; ``None`` without sections).
    """

    t: Float[Array, " n_t"]
    axle_position: Float[Array, "n_t n_axles"]
    vehicle_displacement: Float[Array, "n_t n_vehicle_dof"]
    vehicle_velocity: Float[Array, "n_t n_vehicle_dof"]
    vehicle_acceleration: Float[Array, "n_t n_vehicle_dof"]
    contact_force: Float[Array, "n_t n_axles"]
    contact_displacement: Float[Array, "n_t n_axles"]
    road_elevation: Float[Array, "n_t n_axles"]
    modal_displacement: Float[Array, "n_t n_modes"]
    modal_velocity: Float[Array, "n_t n_modes"]
    modal_acceleration: Float[Array, "n_t n_modes"]
    modal_stiffness: Float[Array, " n_modes"]
    mode_shapes: Float[Array, "n_dof n_modes"]
    length: Float[Array, ""]
    static_load: Float[Array, " n_axles"]
    contact_residual: Float[Array, " n_t"]
    n_elements: int
    dof_names: tuple[str, ...]
    points: Float[Array, " n_points"] | None = None
    bridge_displacement_at_points: Float[Array, "n_t n_points"] | None = None
    bridge_velocity_at_points: Float[Array, "n_t n_points"] | None = None
    bridge_acceleration_at_points: Float[Array, "n_t n_points"] | None = None
    residual_flexibility: Float[Array, "n_dof n_dof"] | None = None
    sections: Float[Array, " n_sections"] | None = None
    bending_moment: Float[Array, "n_t n_sections"] | None = None
    shear_force: Float[Array, "n_t n_sections"] | None = None

    def _at_run_points(self, stored, x):
        """A deck's history at (x, y) points (m) that its run computed: those columns of ``stored``.

        A deck's response is interpolated inside the time loop only (its
        mode shapes need the deck's interpolation rule), at
        ``SaveAt.bridge_points``; ``x`` (2,) or (n, 2) must be among them.
        """
        if not (v.is_concrete(x) and v.is_concrete(self.points)):
            raise ValueError("x: a deck's response at traced points is the run's bridge_*_at_points")
        q = np.asarray(x, float)
        if q.ndim not in (1, 2) or q.shape[-1] != 2:
            raise ValueError(f"x: a deck's points are (x, y) pairs (m), got shape {q.shape}")
        own = np.asarray(self.points, float).reshape(-1, 2) if self.points is not None else np.zeros((0, 2))
        cols = []
        for p in np.atleast_2d(q):
            hit = np.flatnonzero(np.all(own == p, axis=1))
            if hit.size == 0 or stored is None:
                raise ValueError(f"x: {p.tolist()} m is not one of the points the run computed, "
                                 f"{own.tolist()} (a deck's response is computed inside the time loop, at "
                                 f"SaveAt(bridge_points=...))")
            cols.append(int(hit[0]))
        out = jnp.asarray(stored)[:, np.asarray(cols, int)]
        return out[:, 0] if q.ndim == 1 else out

    def _field(self, modal, x):
        x_arr = jnp.atleast_1d(jnp.asarray(x, self.t.dtype))
        shapes = interpolate(self.mode_shapes, x_arr, self.length, self.n_elements)  # (nx, n_modes)
        out = modal @ shapes.T
        return out[:, 0] if jnp.ndim(x) == 0 else out

    def bridge_displacement(self, x: Float[ArrayLike, ""] | Float[ArrayLike, " n_points"]
                            ) -> Float[Array, " n_t"] | Float[Array, "n_t n_points"]:
        """Total beam deflection (m, static sag included) at ``x`` (m): (n_t,) or (n_t, len(x)).

        On a deck (``n_elements`` 0) ``x`` is an (x, y) pair (m) or (n, 2)
        pairs among the run's ``points``: their in-loop histories.

        With the static correction, the modes' part plus the left-out modes'
        quasi-static deflection ``−Σ_a R(x, x_a) P_a`` (``vbijax._residual_flexibility``).
        """
        if self.n_elements == 0:
            return self._at_run_points(self.bridge_displacement_at_points, x)
        out = self._field(self.modal_displacement, x)
        if self.residual_flexibility is None:
            return out
        x_arr = jnp.atleast_1d(jnp.asarray(x, self.t.dtype))
        extra = residual_deflection(self.residual_flexibility, x_arr, self.axle_position, self.contact_force,
                                    self.length, self.n_elements)
        return out + (extra[:, 0] if jnp.ndim(x) == 0 else extra)

    def bridge_velocity(self, x: Float[ArrayLike, ""] | Float[ArrayLike, " n_points"]
                        ) -> Float[Array, " n_t"] | Float[Array, "n_t n_points"]:
        """Beam velocity (m/s) at ``x``."""
        if self.n_elements == 0:
            return self._at_run_points(self.bridge_velocity_at_points, x)
        return self._field(self.modal_velocity, x)

    def bridge_acceleration(self, x: Float[ArrayLike, ""] | Float[ArrayLike, " n_points"]
                            ) -> Float[Array, " n_t"] | Float[Array, "n_t n_points"]:
        """Beam acceleration (m/s²) at ``x``."""
        if self.n_elements == 0:
            return self._at_run_points(self.bridge_acceleration_at_points, x)
        return self._field(self.modal_acceleration, x)

    @property
    def on_bridge(self) -> Bool[Array, "n_t n_axles"]:
        """(n_t, n_axles) bool: the axle is on the span."""
        return (self.axle_position >= 0.0) & (self.axle_position <= self.length)

    @property
    def lift_off(self) -> Bool[Array, "n_t n_axles"]:
        """(n_t, n_axles) bool: tyre force below 0.1 % of its static load (airborne, or
        in tension under ``LinearContact``)."""
        return self.contact_force < 1e-3 * self.static_load

    @property
    def finite(self) -> Bool[Array, ""]:
        """Scalar bool: every response value is finite (False flags an unstable run)."""
        leaves = (self.vehicle_acceleration, self.contact_force, self.modal_acceleration)
        return jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in leaves]))


def _vehicles(vehicle, speed, acceleration, approach_length):
    if isinstance(vehicle, MovingVehicle):
        return (vehicle,)
    if isinstance(vehicle, Sequence) and not isinstance(vehicle, str):
        items = tuple(vehicle)
        if not items or not all(isinstance(i, MovingVehicle) for i in items):
            raise ValueError("vehicle: a sequence must hold vb.MovingVehicle entries (one per vehicle)")
        if speed is not None:
            raise ValueError("speed: give speeds per vehicle in vb.MovingVehicle, not both")
        return items
    if not isinstance(vehicle, Vehicle):
        raise ValueError(f"vehicle: must be a vbijax vehicle or a list of vb.MovingVehicle, got {type(vehicle).__name__}")
    if speed is None:
        raise ValueError("speed: required (m/s, > 0)")
    v.check_positive("speed", speed)
    v.check_nonnegative("approach_length", approach_length)
    # Plain arithmetic on concrete values: a JAX op would stage them inside a user's jit.
    start = -float(approach_length) if v.is_concrete(approach_length) else -approach_length
    return (MovingVehicle(vehicle, speed, start, acceleration),)


def _span(bridge):
    """The bridge's length (m): a beam's, or a deck's extent along x."""
    return deck_model.length(bridge) if deck_model.is_deck(bridge) else bridge.length


def _end_time(beam, moving):
    """Time at which the last axle of the last vehicle leaves the span (concrete inputs)."""
    return max(exit_time(float(_span(beam)), float(mv.start), float(mv.speed), float(mv.acceleration),
                         np.asarray(mv.vehicle.offsets(), float).tolist()) for mv in moving)


def _drive(beam, moving, road, t, wheel_lines=None):
    """Per-step inputs of the scan: contact elements, masked shape functions, road. On a deck: each
    wheel's rule on its track ``wheel_lines`` (``vbijax._deck_model.line_rule``; the tracks' y, lane_offset
    plus the wheels' lateral offsets, are in the system's track tables)."""
    pos, vel, lat = [], [], []
    for mv in moving:
        lin = mv.vehicle.as_linear()
        x_front = mv.start + mv.speed * t + 0.5 * mv.acceleration * t * t
        pos.append(x_front[:, None] - lin.axle_offsets[None, :])
        vel.append(jnp.broadcast_to((mv.speed + mv.acceleration * t)[:, None], (t.shape[0], lin.n_axles)))
        lat.append(lin.lateral())
    x = jnp.concatenate(pos, axis=1)
    xdot = jnp.concatenate(vel, axis=1)
    lateral = jnp.concatenate(lat)  # each contact's offset from its vehicle's centre line (m, left positive)
    if deck_model.is_deck(beam):
        line_start, line_shape = deck_model.line_rule(beam, x, wheel_lines)
        contact = {"line_start": line_start, "line_shape": line_shape}
    else:
        elem, xi = locate(x, beam.length, beam.n_elements)
        on = (x >= 0.0) & (x <= beam.length)
        contact = {"element": elem, "shape": hermite(xi, beam.element_length) * on[..., None]}
    if road is None:
        r = jnp.zeros_like(x)
        rd = jnp.zeros_like(x)
    else:
        r, slope = road.at(x, lateral)
        rd = slope * xdot
    return x, {**contact, "road": r, "road_rate": rd}


def build_system(beam: Beam, moving, contact, gravity, n_modes, undamaged=None, static_correction=False,
                 lane_offset=0.0, wheel_lines=None) -> CoupledSystem:
    """Assemble the coupled system (traceable); ``undamaged`` as ``vbijax._beam.undamaged_eigen`` gives it.

    ``static_correction``: keep the residual flexibility of the modes left
    out (when ``n_modes`` truncates the basis; with all modes it is zero);
    on a deck also between the tracks of ``wheel_lines``
    (``vbijax._deck_model.wheel_lines``) at ``lane_offset``.
    """
    track_shapes = track_residual = track_flexibility = None
    if deck_model.is_deck(beam):
        omega2, phi, modal_damping = deck_model.modes(beam, n_modes, undamaged)
        truncated = phi.shape[1] < deck_model.n_available(beam)
        corrected = static_correction and truncated
        residual = deck_model.residual_flexibility(beam, phi) if corrected else None
        lateral = jnp.concatenate([jnp.atleast_1d(mv.vehicle.lateral()) for mv in moving])
        first = np.array([wheel_lines.index(k) for k in range(max(wheel_lines) + 1)])  # a wheel of each line
        tracks = deck_model.track_reduction(beam, lane_offset + lateral[first])
        track_shapes = deck_model.on_tracks(tracks, phi)
        if corrected:
            track_residual = deck_model.track_residual(beam, phi, tracks)
            track_flexibility = deck_model.on_tracks(tracks, track_residual)
        n_elements = 0
    else:
        omega, phi = beam._modes(n_modes, undamaged=undamaged)
        truncated = phi.shape[1] < beam.free_dofs.size
        residual = residual_flexibility(beam, phi) if static_correction and truncated else None
        alpha_r, beta_r = beam._rayleigh_coefficients(undamaged)
        omega2, modal_damping, n_elements = omega**2, alpha_r + beta_r * omega**2, beam.n_elements
    lins = [mv.vehicle.as_linear() for mv in moving]
    loads, solved, forced, a0 = [], [], [], 0
    for mv, lin in zip(moving, lins):
        loads.append(mv.vehicle.static_axle_loads(gravity))
        idx = list(range(a0, a0 + lin.n_axles))
        (forced if isinstance(mv.vehicle, MovingForce) else solved).extend(idx)
        a0 += lin.n_axles
    n_v = sum(l.n_dof for l in lins)
    lmat = jnp.zeros((a0, n_v))
    i = j = 0
    for lin in lins:
        lmat = lmat.at[i:i + lin.n_axles, j:j + lin.n_dof].set(lin.contact_matrix)
        i, j = i + lin.n_axles, j + lin.n_dof
    load = jnp.concatenate(loads)
    k = jnp.concatenate([l.tyre_stiffness for l in lins])
    return CoupledSystem(
        omega2, modal_damping, phi, _span(beam),
        _block_diag([l.mass for l in lins]), _block_diag([l.damping for l in lins]),
        _block_diag([l.stiffness for l in lins]), lmat, k, jnp.concatenate([l.tyre_damping for l in lins]),
        load, contact.static_compression(load, k), contact, n_elements, tuple(solved), tuple(forced),
        residual, track_shapes, track_residual, track_flexibility,
    )


def _static_start(system: CoupledSystem, drive0):
    """Vehicle displacement at rest on the road at t₀ with the bridge undeformed.

    Solves ``K_v y = Lᵀ(P(δ_s + r₀ − L y) − P_s)``: one linear solve for the
    linear law, Newton from that point for the smooth one.
    """
    if not system.n_vehicle_dof:
        return jnp.zeros(0)
    lmat, k, c = system.contact_matrix, system.tyre_stiffness, system.tyre_damping
    r0 = drive0["road"]
    y = jnp.linalg.solve(system.vehicle_stiffness + lmat.T @ (k[:, None] * lmat), lmat.T @ (k * r0))
    if system.law.linear:
        return y

    def newton(_, y):
        delta = system.static_compression + r0 - lmat @ y
        res = system.vehicle_stiffness @ y - lmat.T @ (system.law.force(delta, 0.0 * delta, k, c) - system.static_load)
        tk, _ = system.law.tangent(delta, 0.0 * delta, k, c)
        return y - jnp.linalg.solve(system.vehicle_stiffness + lmat.T @ (tk[:, None] * lmat), res)

    return jax.lax.fori_loop(0, system.law.iterations, newton, y)


def _cast(tree, dtype):
    """Cast the floating leaves of a pytree to ``dtype``."""
    def cast(a):
        return a.astype(dtype) if jnp.issubdtype(jnp.result_type(a), jnp.floating) else a

    return jax.tree_util.tree_map(cast, tree)


def prepare(beam, moving, road, contact, dt, gravity, *, integrator, n_steps, n_modes, dtype=None, undamaged=None,
            static_correction=False, n_valid=None, lane_offset=0.0, wheel_lines=None):
    """Everything the time loop needs, built once outside it (traceable).

    The modal decomposition and the static start are always computed in
    float64; with ``dtype=float32`` only the time loop runs in float32 (its
    modal coordinates and equilibrium-relative vehicle DOFs are well scaled,
    whereas a float32 eigensolve of the beam would not resolve mode 1).
    ``undamaged``: the undamaged beam's eigenpairs where already at hand
    (``vbijax._beam.undamaged_eigen``), else computed here. With
    ``static_correction`` and a truncated basis, the system holds the
    left-out modes' residual flexibility, which the step reads between
    its contact points. ``n_valid`` (≤ ``n_steps``, may be traced): the
    run's own step count when ``n_steps`` is a bucket's (``bucket_steps``);
    the drive stops at its end time, and the steps after it are trimmed by
    the caller. ``lane_offset`` (m): on a deck, the y of the vehicles' centre line; ``wheel_lines``
    there: each wheel's track (``vbijax._deck_model.wheel_lines``).
    Returns ``(system, stepper, state0, rest, t, x, drive)``.
    """
    system = build_system(beam, moving, contact, gravity, n_modes, undamaged, static_correction, lane_offset,
                          wheel_lines)
    steps = jnp.arange(n_steps + 1)
    t = dt * (steps if n_valid is None else jnp.minimum(steps, n_valid))
    x, drive = _drive(beam, moving, road, t, wheel_lines)
    first = jax.tree_util.tree_map(lambda a: a[0], drive)
    rest = jax.tree_util.tree_map(lambda a: a[1:], drive)
    stepper = integrator.factorise(system, dt)
    state0 = integrator.init(system, stepper, first, _static_start(system, first))
    if dtype is not None and jnp.dtype(dtype) != jnp.result_type(float):
        system, stepper, state0, rest = _cast((system, stepper, state0, rest), dtype)
    return system, stepper, state0, rest, t, x, drive


#: Largest modal basis whose time loop runs with the scenario axis last under ``vmap`` (and so in
#: ``vbijax.sweep``); with more modes the leading axis measured as fast or faster (CHANGELOG).
TRAILING_MAX_MODES = 32


#: Scenarios per group of a ``vmap`` of ``simulate`` on CPU (see ``vbijax._batching.vmap_in_chunks``):
#: small enough that a group's set-up and time loop work in cache; 16 measured fastest of 16 to
#: 1024 with 12 modes and with all modes of the verification half car (CHANGELOG).
VMAP_GROUP = 16


def vmap_group(backend: str | None = None) -> int:
    """Scenarios per group of a ``vmap`` of ``simulate`` on ``backend`` (default: JAX's default
    backend): ``VMAP_GROUP`` on CPU; on an accelerator the whole batch, one group, since its
    thousands of threads need every scenario at once and groups run one after the other (not yet
    measured on a GPU: ``benchmarks/gpu.py`` times both layouts)."""
    return VMAP_GROUP if (jax.default_backend() if backend is None else backend) == "cpu" else 2**31 - 1


#: Reverse-mode memory (bytes) up to which the default keeps every step's carry.
CARRY_BUDGET = 64 * 2**20


def auto_checkpoint(n_steps: int, carry_bytes: int = 0) -> int:
    """Default checkpointing of the time loop for ``n_steps`` steps of a
    ``carry_bytes`` state: blocks of √n steps (O(√n) states) where the loops
    run as single kernels (``vbijax._xla_flags.small_loops``: CPU), else 1
    (every step's state kept, its internals recomputed in the reverse pass)
    while the states fit in ``CARRY_BUDGET``, and √n blocks beyond.

    The faster scheme depends on the runtime: as single kernels blocks are
    faster than per-step checkpoints, on XLA's thunk runtime the reverse
    (measured on the verification half car's gradient; CHANGELOG).
    """
    block = max(int(math.ceil(math.sqrt(n_steps))), 2)
    if small_loops() or n_steps * carry_bytes > CARRY_BUDGET:
        return block
    return 1


def integrate(integrator, system, stepper, state0, rest, emit, checkpoint_every=None):
    """Run the time loop; ``emit(state)`` picks what is kept per step.

    Returns the stacked outputs with the start state's first. What reverse
    mode stores (forward runs are unaffected): ``checkpoint_every = 0``
    every intermediate of every step; ``1`` only each step's state (the
    step is rematerialised under ``jax.checkpoint`` in the reverse pass);
    ``b ≥ 2`` one state per block of b steps (each block recomputed, then
    stepped back: memory n/b + b states). ``None``: see
    ``auto_checkpoint``.
    """
    n = jax.tree_util.tree_leaves(rest)[0].shape[0]

    def body(state, d):
        new = integrator.step(system, stepper, state, d)
        return new, emit(new)

    carry_bytes = sum(a.size * a.dtype.itemsize for a in jax.tree_util.tree_leaves(state0))
    block = auto_checkpoint(n, carry_bytes) if checkpoint_every is None else int(checkpoint_every)
    if block == 1:
        # No optimisation barrier: the scan's loop boundary already keeps XLA from merging the
        # recomputation with the forward step, and the barrier slows the gradient.
        _, hist = jax.lax.scan(jax.checkpoint(body, prevent_cse=False), state0, rest)
    elif block <= 0 or block >= n:
        _, hist = jax.lax.scan(body, state0, rest)
    else:
        n_blocks = -(-n // block)
        run_block = jax.checkpoint(lambda st, blk: jax.lax.scan(body, st, blk))
        _, hist = jax.lax.scan(run_block, state0,
                               jax.tree_util.tree_map(lambda a: split_leading(a, n_blocks, block), rest))
        hist = jax.tree_util.tree_map(lambda a: a.reshape((n_blocks * block,) + a.shape[2:])[:n], hist)
    return jax.tree_util.tree_map(lambda a0, a: jnp.concatenate([a0[None], a], axis=0), emit(state0), hist)


@partial(jax.jit, static_argnames=("integrator", "n_steps", "n_modes", "dtype", "checkpoint_every",
                                   "acceleration_output", "static_correction", "channels", "midspan_first",
                                   "wheel_lines"))
def _run(beam, moving, road, contact, dt, gravity, undamaged, points, sections, n_valid=None, lane_offset=0.0, *,
         integrator,
         n_steps, n_modes, dtype=None, checkpoint_every=None, acceleration_output="equilibrium",
         static_correction=False, channels=None, midspan_first=False, wheel_lines=None) -> Result | dict:
    # lane_offset enters as an argument: the batching and derivative rules of vmap_in_chunks must not
    # close over the caller's traced values.
    def core(beam, moving, road, contact, dt, gravity, undamaged, points, sections, lane_offset):
        system, stepper, state0, rest, t, x, drive = prepare(
            beam, moving, road, contact, dt, gravity, integrator=integrator, n_steps=n_steps, n_modes=n_modes,
            dtype=dtype, undamaged=undamaged, static_correction=static_correction, n_valid=n_valid,
            lane_offset=lane_offset, wheel_lines=wheel_lines)
        residual = system.residual_flexibility
        deck = deck_model.is_deck(beam)
        n_p = points.shape[0]
        section = rows_of(beam, sections) if sections.shape[0] else None  # (M rows, V rows), (n_s, n_dof)
        # One matrix of rows for the displacement at points and the section forces: one product per step.
        shapes = _point_shapes(beam, system.mode_shapes, points)
        if section is not None:
            shapes = jnp.concatenate([shapes, section[0] @ system.mode_shapes, section[1] @ system.mode_shapes])
        shapes = shapes.astype(state0.bridge.dtype)

        def loop(system, stepper, state0, rest, shapes, checkpoint_every=checkpoint_every):
            def emit(s):
                # Inside the loop, so that a caller who keeps only accelerations stores
                # no displacement or force histories to compute them afterwards.
                s = s if acceleration_output == "algorithmic" else equilibrium_acceleration(system, stepper, s)
                return {"q": s.q, "qd": s.qd, "qdd": s.qdd, "y": s.y, "yd": s.yd, "ydd": s.ydd, "p": s.p,
                        "gap": s.gap, "residual": s.residual,
                        "wp": matvec(shapes, s.q), "vp": matvec(shapes[:n_p], s.qd),
                        "ap": matvec(shapes[:n_p], s.qdd)}

            return integrate(integrator, system, stepper, state0, rest, emit, checkpoint_every)

        if system.mode_shapes.shape[1] <= TRAILING_MAX_MODES:
            # Under vmap, scenarios last: every operation of a step a loop over them (see _small).
            # Not differentiated, the loop needs no checkpoints.
            loop = vmap_batch_last(loop, ("const", "const", "carry", "shared", "const"),
                                   partial(loop, checkpoint_every=0))
        # A deck's step reads R only through the tracks: R itself stays out of the loop (and, when the
        # caller keeps channels only, out of the program).
        hist = loop(dataclasses.replace(system, residual_flexibility=None) if deck else system, stepper, state0, rest,
                    shapes)
        names = sum((tuple(mv.vehicle.dof_names) for mv in moving), ())
        t, x, road_elev, residual, track_residual, track_shape = _cast(
            (t, x, drive["road"], residual, system.track_residual, drive.get("line_shape")), hist["q"].dtype)
        # A deck's outputs read R through the tracks (R Lᵀ): R itself only goes into the Result.
        wp, moment, shear = _section_histories(hist, n_p, section, track_residual if deck else residual, x, beam,
                                               drive.get("line_start"), track_shape)
        hist = {**hist, "wp": wp}
        if residual is not None and deck:
            hist["wp"] = hist["wp"] + deck_model.residual_deflection(
                track_residual, *deck_model.contact_rule(beam, points[:, 0], points[:, 1]),
                *deck_model.on_track_rule(drive["line_start"], track_shape), hist["p"])
        elif residual is not None:
            hist["wp"] = hist["wp"] + residual_deflection(residual, points, x, hist["p"], beam.length,
                                                          beam.n_elements)
        result = Result(
            t=t, axle_position=x, vehicle_displacement=hist["y"], vehicle_velocity=hist["yd"],
            vehicle_acceleration=hist["ydd"], contact_force=hist["p"],
            contact_displacement=hist["gap"] + hist["y"] @ system.contact_matrix.T, road_elevation=road_elev,
            modal_displacement=hist["q"], modal_velocity=hist["qd"], modal_acceleration=hist["qdd"],
            modal_stiffness=system.bridge_stiffness,
            mode_shapes=system.mode_shapes, length=_cast(system.length, hist["q"].dtype),
            static_load=system.static_load, contact_residual=hist["residual"], n_elements=system.n_elements,
            dof_names=names, points=points, bridge_displacement_at_points=hist["wp"],
            bridge_velocity_at_points=hist["vp"], bridge_acceleration_at_points=hist["ap"],
            residual_flexibility=residual, sections=sections if section is not None else None,
            bending_moment=moment, shear_force=shear,
        )
        return result if channels is None else select_channels(result, channels, midspan_first)

    # Under vmap, groups of scenarios one after the other: a group's set-up and loop stay in cache.
    return vmap_in_chunks(core, vmap_group())(beam, moving, road, contact, dt, gravity, undamaged, points,
                                             sections, lane_offset)


def _section_histories(hist, n_p, section, residual, x, beam, line_start, line_shape):
    """``(w at points (n_t, n_p), M, V (n_t, n_s))`` from the loop's rows (the ``n_p`` point rows, then
    the sections'), M and V with the left-out modes' quasi-static part under the static correction
    (``residual``: a beam's R, a deck's ``R Lᵀ`` read through the line rule); ``(w, None, None)``
    without sections."""
    if section is None:
        return hist["wp"], None, None
    rows = hist["wp"][:, n_p:]
    n_s = rows.shape[1] // 2
    out = [rows[:, :n_s], rows[:, n_s:]]
    if residual is not None:
        for k, r in enumerate(section):
            flex = r.astype(residual.dtype) @ residual  # the output's row of R (a deck's: of R Lᵀ)
            if deck_model.is_deck(beam):
                out[k] = out[k] + deck_model.residual_response(
                    flex, *deck_model.on_track_rule(line_start, line_shape), hist["p"])
            else:
                out[k] = out[k] + residual_response(flex, x, hist["p"], beam.length, beam.n_elements)
    return hist["wp"][:, :n_p], out[0], out[1]


def _point_shapes(bridge, phi, points):
    """The mode shapes at the output points: (n_p, n_modes)."""
    if deck_model.is_deck(bridge):
        index, weight = deck_model.contact_rule(bridge, points[:, 0], points[:, 1])
        return jnp.sum(weight[:, :, None] * phi[index], axis=1)
    return interpolate(phi, points, bridge.length, bridge.n_elements)


def simulate(
    beam: Beam,
    vehicle: Vehicle | Sequence[MovingVehicle],
    speed: Float[ArrayLike, ""] | None = None,
    dt: float = 1e-3,
    road: Profile | None = None,
    integrator: Integrator | None = None,
    contact: ContactLaw | None = None,
    *,
    acceleration: Float[ArrayLike, ""] = 0.0,
    approach_length: Float[ArrayLike, ""] = 0.0,
    duration: float | None = None,
    n_modes: int | str | None = "auto",
    gravity: Float[ArrayLike, ""] = 9.81,
    dtype=None,
    checkpoint_every: int | None = None,
    saveat: SaveAt | None = None,
    static_correction: bool = True,
    lane_offset: Float[ArrayLike, ""] = 0.0,
) -> Result | dict:
    """Simulate vehicles crossing a beam or a deck; returns a ``Result``.

    ``beam``: a ``vb.Beam``, or a 3D deck, ``vb.Grillage`` or
    ``vb.ModalBridge``, on which each wheel runs along y = ``lane_offset``
    (m) + its lateral offset (``Vehicle.lateral``); on a deck
    ``SaveAt.bridge_points`` are (x, y) pairs; a grillage takes the static
    correction as a beam does, a modal bridge (no stiffness matrix) has none,
    so there ``n_modes="auto"`` keeps every mode and a truncated basis needs
    ``static_correction=False``.

    ``vehicle``: a vehicle (with ``speed`` m/s, ``acceleration`` m/s² and
    ``approach_length`` m of rigid road before the bridge; its first axle
    starts at ``x = −approach_length``), or a list of
    ``vbijax.MovingVehicle`` with their own starts and speeds.
    ``dt`` s; ``road`` a ``Profile`` or ``None`` (smooth);
    ``integrator`` ``HHT`` (default α = −0.41421) or ``Newmark``;
    ``contact`` ``LinearContact`` (default) or ``SmoothContact``.
    ``duration`` (s) defaults to the time the last axle leaves the span and
    must be given when speeds are traced (``vmap``/``grad`` over speed).
    ``n_modes``: bridge modes kept; ``"auto"`` (default) every mode up to
    ``max(1.5 kHz, 1.2/dt)`` (``vbijax.auto_n_modes``, chosen by measured
    accuracy), an int the first ``n_modes``, ``None`` all of them (the
    finite-element model exactly).
    ``gravity`` m/s². ``dtype``: ``None`` (float64) or ``jnp.float32`` to run
    the time loop in float32 (set-up still in float64; within 1 % of float64
    on the verification cases, see ``tests/test_precision.py``).
    ``checkpoint_every``: what reverse mode stores, see
    ``vbijax._simulate.integrate``: ``0`` everything, ``1`` each step's
    state (the default while those fit in 64 MiB), ``b`` one state per
    block of b steps (the default beyond, b = √n_steps).
    ``saveat``: what the run keeps (``vbijax.SaveAt``; the same object
    ``vbijax.sweep`` takes). Default: everything, as a ``Result``, with
    the accelerations in equilibrium at each output time; with
    ``SaveAt(channels=...)`` the named channels only, as
    ``{name: (n_t, …), "t": (n_t,)}``; ``SaveAt(bridge_points=...)`` adds
    the beam's response at those points, computed inside the time loop
    (``Result.bridge_*_at_points``; the same as ``Result.bridge_*(x)``
    afterwards, but a caller who keeps only these, e.g. under ``vmap``,
    has no modal histories stored).
    ``static_correction`` (with a truncated basis): the modes left out
    respond quasi-statically, through their residual flexibility
    ``R = K⁻¹ − Φ Ω⁻² Φᵀ`` between the contact points inside the step and at
    the output points (``vbijax._residual_flexibility``), so that the static
    deflection is exact whatever ``n_modes``; ``False`` drops them.

    Called eagerly, the first step count of a program runs as it is and
    any other on a bucket of step counts (at most 25 % more steps, four
    buckets per doubling; ``vbijax._step_buckets``), so that a loop over
    speeds compiles a few programs, not one per speed; the extra steps are
    trimmed from the result. Under a caller's ``jit``, ``vmap`` or ``grad``
    it runs its own step count.

    At t = 0 the vehicles are at rest in static equilibrium on the road, the
    bridge undeformed. Works under ``jit``, ``vmap`` and ``grad``; computes in
    float64 (enable JAX's x64 mode). Under ``vmap`` the scenarios run in
    groups of ``VMAP_GROUP`` on CPU (on an accelerator, in one group), with up to ``TRAILING_MAX_MODES`` modes
    stepped with the scenario axis last (``vbijax._batching``); values and
    derivatives are those of the plain ``vmap``.
    """
    v.require_x64("simulate")
    deck = deck_model.is_deck(beam)
    if not (isinstance(beam, Beam) or deck):
        raise ValueError(f"beam: must be a vb.Beam, vb.Grillage or vb.ModalBridge, got {type(beam).__name__}")
    integrator = _HHT if integrator is None else integrator
    if not isinstance(integrator, Integrator):
        raise ValueError(f"integrator: must be vb.HHT or vb.Newmark, got {type(integrator).__name__}")
    contact = _LINEAR if contact is None else contact
    if not isinstance(contact, ContactLaw):
        raise ValueError(f"contact: must be vb.LinearContact or vb.SmoothContact, got {type(contact).__name__}")
    if road is not None and not isinstance(road, (Profile, TwoTrackRoad)):
        raise ValueError("road: must be a vb.Profile (e.g. from vb.iso8608), a vb.TwoTrackRoad or None, got "
                         f"{type(road).__name__}")
    v.check_positive("dt", dt)
    v.check_positive("gravity", gravity)
    if not deck:
        _check_beam(beam)
    moving = _vehicles(vehicle, speed, acceleration, approach_length)
    for mv in moving:
        check_lane(beam, mv.vehicle, lane_offset)
    if deck:
        n_modes = deck_model.resolve_n_modes(n_modes, beam, dt)
    else:
        n_modes = resolve_n_modes(n_modes, beam, dt)
    if duration is None:
        kinematics = [(mv.speed, mv.start, mv.acceleration, mv.vehicle.offsets()) for mv in moving]
        if not v.is_concrete((_span(beam), kinematics, dt)):
            raise ValueError("duration: required (s) when the beam length, speeds or dt are traced")
        duration = _end_time(beam, moving)
    v.check_positive("duration", duration)
    if not v.is_concrete((duration, dt)):
        raise ValueError("duration/dt: must be concrete numbers (they fix the number of steps)")
    n_steps = step_count(float(duration), float(dt))
    if road is not None and v.is_concrete((road.x, [(mv.speed, mv.start, mv.acceleration, mv.vehicle.offsets())
                                                    for mv in moving])):
        check_road_covers(road, moving, n_steps * float(dt))
    dtype = _check_dtype(dtype)
    if checkpoint_every is not None:
        v.check_int("checkpoint_every", checkpoint_every, 0)
    saveat = check_saveat(saveat)
    if deck:
        points = check_deck_points(saveat, beam)
        sections = deck_model.check_sections(saveat.sections, beam)
    else:
        points = _check_points(saveat.points(beam.length), beam)
        sections = _check_points(saveat.sections, beam, "saveat.sections")
    static_correction = check_static_correction(static_correction, beam, n_modes)
    static = dict(integrator=integrator, n_modes=n_modes, dtype=dtype, checkpoint_every=checkpoint_every,
                  acceleration_output=saveat.acceleration, static_correction=static_correction,
                  channels=saveat.channels, midspan_first=saveat.midspan_first,
                  wheel_lines=deck_model.wheel_lines(moving) if deck else None)
    gravity = np.float64(gravity) if v.is_concrete(gravity) else gravity
    undamaged = deck_model.undamaged(beam) if deck else undamaged_eigen(beam)
    dynamic = (beam, moving, road, contact, np.float64(dt), gravity, undamaged, points, sections)
    # Called eagerly (no caller's trace), a step count other than the first met by this program
    # runs on a bucket's, so that nearby speeds share one compiled program; under a trace, its own.
    eager = is_eager(dynamic)
    n_run = run_length(n_steps, signature(tuple(static.items()), dynamic)) if eager else n_steps
    out = _run(*dynamic, np.int32(n_steps) if eager else None, lane_offset, n_steps=n_run, **static)
    return out if n_run == n_steps else trim_steps(out, n_steps + 1)


#: The defaults, built once (a construction's checks cost as much as a warm run's dispatch).
_HHT = HHT()
_LINEAR = LinearContact()


def check_saveat(saveat) -> SaveAt:
    """``saveat`` as a ``SaveAt`` (``None``: the default one)."""
    if saveat is None:
        return SaveAt()
    if not isinstance(saveat, SaveAt):
        raise ValueError(f"saveat: must be a vb.SaveAt or None, got {type(saveat).__name__}")
    return saveat


def check_static_correction(value, beam, n_modes: int | None = None) -> bool:
    """``static_correction`` as a bool; refused for a beam without a static solve (a mechanism). On a
    deck, the deck's rule (``vbijax._deck_model.check_static_correction``, which needs the kept
    ``n_modes``: ``None`` for all)."""
    if deck_model.is_deck(beam):
        return deck_model.check_static_correction(value, beam, n_modes)
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"static_correction: must be True or False, got {value!r}")
    if value and v.is_concrete(dataclasses.replace(beam, stiffness_factors=None)) and beam._is_mechanism():
        raise ValueError("static_correction: the beam's static solve is singular (a mechanism: a rigid-body "
                         "mode is left free); add supports, or pass static_correction=False")
    return bool(value)


def check_deck_points(saveat: SaveAt, deck):
    """A deck's ``saveat.bridge_points`` as (n_p, 2) positions (x, y) in m, checked; the channels a beam
    has and a deck has not (midspan) refused by name."""
    if saveat.midspan_first:
        raise ValueError("saveat.channels: midspan_* channels are a beam's; on a deck give (x, y) "
                         "bridge_points and the bridge_* channels")
    return deck_model.check_points(saveat.bridge_points, deck)


def _check_points(points, beam: Beam, name: str = "saveat.bridge_points"):
    """``SaveAt.bridge_points`` (or ``sections``) as a float array (n_p,), checked to lie on the span where
    concrete (``SaveAt`` has checked concrete points to be finite)."""
    concrete = v.is_concrete(points)
    xp = np if concrete else jnp
    pts = xp.atleast_1d(xp.asarray(points, dtype=float))
    if pts.ndim != 1:
        raise ValueError(f"{name}: must be a sequence of positions (m), got shape {pts.shape}")
    if concrete:
        L = v.concrete_float(beam.length)
        if L is not None and not np.all((pts >= 0) & (pts <= L)):
            raise ValueError(f"{name}: must lie in [0, {L:g}] m, got {pts.tolist()}")
    return pts


def _check_dtype(dtype):
    if dtype is None:
        return None
    try:
        dt_ = jnp.dtype(dtype)
    except TypeError:
        raise ValueError(f"dtype: must be float64 or float32, got {dtype!r}") from None
    if dt_ not in (jnp.dtype("float64"), jnp.dtype("float32")):
        raise ValueError(f"dtype: must be float64 or float32, got {dtype!r}")
    return None if dt_ == jnp.dtype("float64") else "float32"


def _check_beam(beam: Beam) -> None:
    if v.recall("simulate.beam", beam, False):
        return  # the same beam passed these checks last time
    v.check_positive("beam.length", beam.length)
    v.check_positive("beam.flexural_rigidity", beam.flexural_rigidity)
    v.check_positive("beam.mass_per_length", beam.mass_per_length)
    v.check_shape("beam.stiffness_factors", beam.stiffness_factors, (beam.n_elements,))
    v.check_range("beam.stiffness_factors", beam.stiffness_factors, 0.0, 1.0, low_open=True)
    v.remember("simulate.beam", beam)


def check_lane(bridge, vehicle: Vehicle, lane_offset: Float[ArrayLike, ""]) -> None:
    """Raise ``ValueError`` unless ``vehicle``'s wheels, its centre line at y = ``lane_offset`` (m), are
    on ``bridge``'s width: a deck's, from its first to its last girder (grid) line; a beam has no
    width and takes only 0. Nothing is checked where the values are traced.

    Public for packages built on vbijax (``inverse`` checks its passes with it before tracing).
    """
    if deck_model.is_deck(bridge):
        deck_model.check_wheel_lines(bridge, deck_model.concrete_lateral(vehicle), lane_offset)
    elif v.is_concrete(lane_offset) and np.any(np.asarray(lane_offset, float) != 0.0):
        raise ValueError(f"lane_offset: a beam has no width; it takes only 0, got {lane_offset!r} (a 3D deck, "
                         "vb.Grillage or vb.ModalBridge, has lanes)")


def check_road_covers(road: Profile, moving: Sequence[MovingVehicle], t_end: float) -> None:
    """Raise ``ValueError`` unless the profile ``road`` covers every axle's travel over [0, ``t_end``] s.

    ``moving``: the ``MovingVehicle`` s of the event. Public for packages built
    on vbijax (``inverse`` checks its passes with it before tracing).
    """
    ranges = [mv.axle_range(t_end) for mv in moving]
    lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
    stations = np.asarray(road.x)  # NumPy: indexing a JAX array would stage an op inside jit
    r0, r1 = float(stations[0]), float(stations[-1])
    if lo < r0 - 1e-9 or hi > r1 + 1e-9:
        raise ValueError(
            f"road: the profile covers [{r0:g}, {r1:g}] m but the axles travel over [{lo:g}, {hi:g}] m; "
            "extend it (e.g. vb.iso8608(..., start=..., length=...))"
        )
