"""A 3D deck (``Grillage`` or ``ModalBridge``) as the time loop sees it: modes, modal damping, the
deck rule at the wheels, and the checks of a run on it.

The coupled step is the same as on a beam (``vbijax._simulate``): the bridge
in modal coordinates, the tyres through the mode shapes at the contact
points. On a deck a contact point is (x, y): x from the vehicle's motion,
y = ``lane_offset`` + the wheel's lateral offset (``Vehicle.lateral``), and
its mode-shape values come from the deck rule (``vbijax._deck_field``). Modal
damping is ``2 ξ_k ω_k`` per mode: the Rayleigh ``α_R + β_R ω_k²`` of a
grillage, the given ratios of a modal bridge. A grillage's truncated basis
takes the static correction as a beam's does (``vbijax._residual_flexibility``).
The step reads both through the wheels' tracks: each wheel runs along a fixed
y, where the deck rule is a beam-like rule of consecutive track values (two per station with slopes)
(``vbijax._deck_field.line_reduction``), so the loop reads ``L Φ`` and
``L R Lᵀ`` by slices as on a beam (``track_reduction``, ``on_tracks``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import _validate as v
from ._beam import undamaged_eigen
from ._grillage import Grillage
from ._modal_basis import AUTO_FREQUENCY, AUTO_STEP_PRODUCT
from ._deck_field import line_reduction, line_weights
from ._modal_bridge import ModalBridge
from ._station_blocks import from_stations, multiply, solve

DECKS = (Grillage, ModalBridge)


def is_deck(bridge) -> bool:
    return isinstance(bridge, DECKS)


def grid(deck):
    """(stations (n_x,), lines (n_y,)): the deck's grid."""
    if isinstance(deck, Grillage):
        return deck.station_positions, deck.girder_y
    return deck.stations, deck.lines


def length(deck):
    """The span (m): the deck runs over 0 ≤ x ≤ length."""
    return deck.length if isinstance(deck, Grillage) else deck.stations[-1]


def n_available(deck) -> int:
    return deck.free_dofs.size if isinstance(deck, Grillage) else deck.n_modes


def undamaged(deck):
    """A grillage's undamaged eigenpairs as cached constants (``vbijax._beam.undamaged_eigen``), else ``None``
    (a modal bridge, or fields that are traced)."""
    return undamaged_eigen(deck) if isinstance(deck, Grillage) else None


def modes(deck, n_modes: int | None, undamaged=None):
    """(ω² (n,), Φ (n_grid, n), modal damping 2ξω (n,)) of the first ``n_modes`` (``None``: all);
    ``undamaged``: the grillage's ``undamaged(deck)``, for its Rayleigh fit."""
    if isinstance(deck, Grillage):
        omega, phi = deck._modes(n_modes, undamaged)
        alpha, beta = deck._rayleigh_coefficients(undamaged)
        return omega**2, phi, alpha + beta * omega**2
    n = deck.n_modes if n_modes is None else n_modes
    omega = deck.omega[:n]
    return omega**2, deck.shapes[:, :n], 2.0 * deck.damping_ratios[:n] * omega


def resolve_n_modes(n_modes, deck, dt, field: str = "n_modes") -> int | None:
    """``n_modes`` for a deck: an int in [1, available], ``None`` (all), or ``"auto"``: for a
    ``Grillage`` every mode up to ``max(AUTO_FREQUENCY, AUTO_STEP_PRODUCT/dt)``, the beam's rule
    (``vbijax.auto_n_modes``), with the static correction for the rest; every mode of a
    ``ModalBridge`` (its exporter chose them, and without a stiffness matrix there is no correction)."""
    available = n_available(deck)
    if isinstance(n_modes, str):
        if n_modes != "auto":
            raise ValueError(f"{field}: must be an int in [1, {available}], None (all modes) or 'auto', "
                             f"got {n_modes!r}")
        if isinstance(deck, ModalBridge):
            return None
        # The undamaged grillage's modes, as for a beam: a vmap over damage keeps one basis size.
        eigen = undamaged_eigen(deck)
        if eigen is None or not v.is_concrete(dt):
            raise ValueError(f"{field}: 'auto' counts the modes of a concrete undamaged grillage at a concrete dt; "
                             "under a trace of its EI, mass, geometry or dt give an int (or None for all modes)")
        omega2 = np.asarray(eigen[0])
        cutoff = max(AUTO_FREQUENCY, AUTO_STEP_PRODUCT / float(dt))
        n_modes = max(int(np.sum(np.sqrt(np.maximum(omega2, 0.0)) / (2.0 * np.pi) <= cutoff)), 1)
    elif n_modes is not None:
        v.check_int(field, n_modes, 1)
        if n_modes > available:
            raise ValueError(f"{field}: must be <= {available} (the deck's modes), got {n_modes}")
    return None if n_modes is None or n_modes >= available else int(n_modes)


def check_static_correction(value, deck, n_modes) -> bool:
    """``static_correction`` on a deck: a grillage's from its stiffness; a modal bridge has none, so
    it is refused there with a truncated basis (where it would matter)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"static_correction: must be True or False, got {value!r}")
    if value and n_modes is not None and isinstance(deck, ModalBridge):
        raise ValueError("static_correction: a ModalBridge has no stiffness matrix for the left-out modes' "
                         "flexibility; with a truncated basis pass static_correction=False, which drops their "
                         "quasi-static deflection, or keep every mode (n_modes=None)")
    return bool(value) and isinstance(deck, Grillage)


def contact_rule(deck, x, y):
    """The deck rule's (indices, weights) at contact points (x, y) of any shape, zero off the deck in x."""
    index, weight = deck.weights(x.reshape(-1), jnp.broadcast_to(y, x.shape).reshape(-1))
    on = ((x >= 0.0) & (x <= length(deck))).reshape(-1, 1)
    return index.reshape(x.shape + index.shape[-1:]), (weight * on).reshape(x.shape + weight.shape[-1:])


def check_wheel_lines(deck, lateral, lane_offset) -> None:
    """Wheels at y = ``lane_offset`` + ``lateral`` (m) on the deck's width, where all three are concrete.

    ``lane_offset``: one, or one per scenario (n,) of a sweep; ``lateral``
    the wheels' offsets (n_axles,), or per scenario (n, n_axles).
    """
    with jax.ensure_compile_time_eval():  # the grid's lines as numbers inside a caller's jit too
        _, lines = grid(deck)
    if not v.is_concrete((lines, lane_offset, lateral)):
        return
    lo, hi = float(np.asarray(lines)[0]), float(np.asarray(lines)[-1])
    lanes = np.asarray(lane_offset, float)
    y = lanes[..., None] + np.asarray(lateral, float)
    off = np.any((y < lo - 1e-9) | (y > hi + 1e-9), axis=-1)
    if np.any(off):
        first = np.unravel_index(np.argmax(off), off.shape) if off.ndim else ()
        where = f" (scenario {first[0]})" if off.ndim else ""
        raise ValueError(f"lane_offset: puts wheels at y = {np.round(y[first], 6).tolist()} m{where}, off the "
                         f"deck's width [{lo:g}, {hi:g}] m (lane_offset {float(lanes[first if lanes.ndim else ()]):g}"
                         " m plus the wheels' lateral offsets)")


def check_points(points, deck):
    """``SaveAt.bridge_points`` on a deck: (n_p, 2) positions (x, y) in m on the deck."""
    concrete = v.is_concrete(points)
    xp = np if concrete else jnp
    pts = xp.asarray(points, dtype=float).reshape(-1, 2) if xp.size(xp.asarray(points)) else xp.zeros((0, 2))
    if concrete and pts.size:
        stations, lines = (np.asarray(a) for a in grid(deck))
        inside = (pts[:, 0] >= 0) & (pts[:, 0] <= float(stations[-1])) & (pts[:, 1] >= lines[0] - 1e-9) \
            & (pts[:, 1] <= lines[-1] + 1e-9)
        if not np.all(inside):
            raise ValueError(f"saveat.bridge_points: on a deck, (x, y) pairs inside [0, {float(stations[-1]):g}] × "
                             f"[{float(lines[0]):g}, {float(lines[-1]):g}] m, got {pts[~inside].tolist()}")
    return pts


def residual_flexibility(deck: Grillage, phi):
    """A grillage's ``R = K⁻¹ − Φ Ω⁻² Φᵀ`` (m/N) on all DOFs, zero where fixed (``vbijax._residual_flexibility``).

    As ``R = K⁻¹ P`` with ``P = I − M Φ Φᵀ`` on the free DOFs (the kept modes' part of a load removed
    before the solve, Craig & Kurdila 2006), as on a beam: ``K`` and ``M`` couple neighbouring
    stations only, so the solve is by station blocks (``vbijax._station_blocks``), O(n_dof²·b) with
    b = 3·n_girders, where a dense Cholesky solve is O(n_dof³).
    """
    x = _left_out_solve(deck, phi, jnp.eye(deck.n_dof, dtype=phi.dtype))
    return 0.5 * (x + x.T)


def _left_out_solve(deck: Grillage, phi, load):
    """``K⁻¹ P load`` (n_dof, k) with ``P = I − M Φ Φᵀ`` on the free DOFs, zero where fixed: the left-out
    modes' static response to the columns of ``load`` (n_dof, k), by one station blocks' solve."""
    order, free = deck._station_order(), deck._free_at_stations()
    mass_phi = multiply(deck._mass_blocks(), phi[order]) * free[:, :, None]
    projected = load[order] * free[:, :, None] - mass_phi @ (phi.T @ load)
    return from_stations(solve(deck._stiffness_blocks(), projected) * free[:, :, None], order)


def concrete_lateral(vehicle):
    """``vehicle.lateral()`` (n_wheels,) m, as numbers wherever the vehicle's fields are numbers, a
    caller's ``jit`` included (there ``jnp`` operations are otherwise staged out as tracers, and every
    wheel would get a track of its own); a tracer where the fields are traced."""
    with jax.ensure_compile_time_eval():
        return vehicle.lateral()


def wheel_lines(moving) -> tuple[int, ...]:
    """Each wheel's track across the deck, as the index of its line: wheels whose lateral offsets are
    equal (concrete numbers: a vehicle's front and rear wheels on one side) share a line, so that the
    step reads the residual flexibility of fewer lines; traced offsets get a line each."""
    lateral = [concrete_lateral(mv.vehicle) for mv in moving]
    if not v.is_concrete(lateral):
        return tuple(range(sum(int(np.size(lat)) for lat in lateral)))
    values = np.concatenate([np.asarray(lat, float).reshape(-1) for lat in lateral])
    return tuple(int(i) for i in np.unique(values, return_inverse=True)[1])


def has_slopes(deck) -> bool:
    """Whether the deck rule reads slopes (a grillage's, a modal bridge's with slopes) or is bilinear."""
    return isinstance(deck, Grillage) or deck.has_slopes


def track_reduction(deck, y_lines):
    """``L``, the line values of the wheels' tracks at ``y_lines`` (n_l,) as rows over the nodal field
    (``vbijax._deck_field.line_reduction``): (index, weight), each (n_L, r), n_L = n_q·n_l·n_stations
    (n_q = 2 with slopes, r = 8; n_q = 1, r = 2 for a bilinear modal bridge)."""
    return tuple(a.reshape(-1, a.shape[-1]) for a in line_reduction(*grid(deck), y_lines, has_slopes(deck)))


def on_tracks(reduction, nodal):
    """``L · nodal`` (n_L, ...) for a nodal array (n_dof, ...): mode shapes, or rows of R.

    A wheel's point on its track reads four consecutive line values (two without slopes, ``line_rule``)
    where the deck rule reads twenty-four nodal values (four), as slices rather than gathers: the step's
    mode shapes ``L Φ`` and, under the static correction, ``L R Lᵀ`` (a fraction of R, which stays in
    cache) are read that way.
    """
    index, weight = reduction
    return jnp.einsum("nk,nk...->n...", weight, nodal[index])


def line_rule(deck, x, lines: tuple[int, ...]):
    """Contact points x (n_t, m) on their lines: the first of the k consecutive entries each reads in
    the tracks' tables (n_t, m) and their weights (n_t, m, k), zero off the deck in x (k = 4 with
    slopes, 2 without)."""
    start, weight = line_weights(grid(deck)[0], x, jnp.broadcast_to(jnp.asarray(lines, jnp.int32), x.shape),
                                 has_slopes(deck))
    on = (x >= 0.0) & (x <= length(deck))
    return start, weight * on[..., None]


def track_residual(deck: Grillage, phi, tracks):
    """``R Lᵀ`` (n_dof, n_L) m/N: the left-out modes' flexibility between every DOF and the line values of
    the wheels' tracks (``track_reduction``), as ``K⁻¹ P Lᵀ`` (``residual_flexibility``) by one station
    blocks' solve with n_L right-hand sides where R takes n_dof. The step reads ``L R Lᵀ``, the outputs
    at points and sections their rows of ``R Lᵀ``; R itself is needed only for ``Result``."""
    index, weight = tracks
    n_values = index.shape[0]
    lt = jnp.zeros((deck.n_dof, n_values), phi.dtype).at[index, np.arange(n_values)[:, None]].add(weight)
    return _left_out_solve(deck, phi, lt)


def on_track_rule(start, weight):
    """The line rule's (start (…, m), weights (…, m, k)) as (indices, weights) of k consecutive
    entries each, for ``residual_response`` on rows of ``track_residual``."""
    return start[..., None] + jnp.arange(weight.shape[-1]), weight


def residual_deflection(residual, point_index, point_weight, index, weight, force):
    """The left-out modes' quasi-static deflection ``−Σ_a R(p, c_a(t)) P_a(t)`` (m) at the output points:
    ``(n_t, n_points)`` from ``residual`` ``R Lᵀ`` (n_dof, n_L, ``track_residual``), the points' deck rule
    (n_p, k), the contacts' rule on their tracks (n_t, m, k, ``on_track_rule``) and the forces (n_t, m)."""
    rows = jnp.einsum("pi,pid->pd", point_weight, residual[point_index])  # (n_p, n_L)
    return residual_response(rows, index, weight, force)


def residual_response(rows, index, weight, force):
    """``−Σ_a r(c_a(t)) P_a(t)`` (n_t, n_p) for rows (n_p, n_L) of any linear output of ``R Lᵀ`` (a
    deflection, a girder's moment), read through the contacts' track rule (n_t, m, k) under the forces
    (n_t, m)."""
    return -jnp.einsum("pnaj,naj,na->np", rows[:, index], weight, force)


def check_sections(sections, deck):
    """``SaveAt.sections`` on a deck: (n_s, 2) pairs (x, y) m, each y on a girder line of a ``Grillage``."""
    concrete = v.is_concrete(sections)
    xp = np if concrete else jnp
    sec = xp.asarray(sections, dtype=float)
    if not sec.size:
        return xp.zeros((0, 2))
    if not isinstance(deck, Grillage):
        raise ValueError("saveat.sections: a modal bridge has no member stiffness to give section forces; "
                         "they need a vb.Grillage (or a vb.Beam)")
    if sec.ndim != 2 or sec.shape[1] != 2:
        raise ValueError(f"saveat.sections: on a deck, (x, y) pairs on girder lines, got shape {sec.shape}")
    if concrete:
        lines = np.asarray(deck.girder_y)
        on_line = np.min(np.abs(sec[:, 1:2] - lines[None, :]), axis=1) <= 1e-6
        inside = (sec[:, 0] >= 0) & (sec[:, 0] <= float(deck.length))
        if not np.all(on_line & inside):
            raise ValueError(f"saveat.sections: on a deck, (x, y) with x in [0, {float(deck.length):g}] m and y "
                             f"on a girder line {lines.tolist()} m, got {sec[~(on_line & inside)].tolist()}")
    return sec
