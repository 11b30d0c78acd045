"""Grillage deck: longitudinal girders joined by transverse members, a 3D bridge as a plane grid.

Girder j runs along x at ``y = girder_y[j]``, cut into ``n_elements`` equal
elements; its nodes sit at the stations ``x_i = i·L/n_elements``. Transverse
members join neighbouring girders at chosen stations. Node (i, j) has the
flat index ``j·(n_elements + 1) + i`` (``_deck_field``'s grid) and three
DOFs: the deflection w (m, up positive) and the slopes ``w_x = ∂w/∂x`` and
``w_y = ∂w/∂y`` (rad), DOF ``3·node + (0, 1, 2)``.

Every member is a 2-node Euler–Bernoulli element with St Venant torsion
(Hambly 1991, *Bridge Deck Behaviour*, ch. 5): a girder element bends in
(w, w_x) and twists in w_y; a transverse member bends in (w, w_y) and twists
in w_x. Slopes rather than right-handed rotations are the DOFs, so the two
kinds of member use the same matrices without sign changes: bending stiffness
``EI/l³·[12, 6l, −12, 6l; …]`` and consistent mass ``ml/420·[156, 22l, 54,
−13l; …]`` (Przemieniecki 1968), torsion stiffness ``GJ/l·[1, −1; −1, 1]``
and consistent torsional inertia ``ρI_p l/6·[2, 1; 1, 2]``.

Members are numbered girder by girder (girder j, element i: ``j·n_elements
+ i``), then the transverse members station by station (``n_girders·
n_elements + c·(n_girders − 1) + j`` joins girders j and j + 1 at the c-th
transverse station). A damage factor multiplies a member's EI.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from . import _validate as v
from ._beam import undamaged_eigen
from ._deck_field import deck_weights, evaluate, spread
from ._eigen import mass_normalised_modes, rayleigh_coefficients, rayleigh_ritz
from ._modal_bridge import ModalBridge
from ._station_blocks import (StationBlocks, assemble, constrain, from_stations, least_schur_eigenvalue, multiply,
                              solve, station_order)

#: Steps of subspace iteration that give a damaged grillage's modes from its undamaged ones (``Grillage._modes``):
#: one left the benchmark deck's run within a few hundredths of a per cent of its basis's own truncation
#: error (docs' theory page, "Decks").
SUBSPACE_STEPS = 1

#: Least eigenvalue of the Jacobi-scaled stiffness's Schur complements below which a grillage is a mechanism: far
#: above a singular K's round-off (1e-15 measured) and far below stable decks' (0.002–0.08 measured, from a
#: 400-element girder to a 2475-DOF grid).
MECHANISM_TOLERANCE = 1e-10


_BENDING_K = np.array([[12.0, 6.0, -12.0, 6.0], [6.0, 4.0, -6.0, 2.0], [-12.0, -6.0, 12.0, -6.0],
                       [6.0, 2.0, -6.0, 4.0]])
_BENDING_M = np.array([[156.0, 22.0, 54.0, -13.0], [22.0, 4.0, 13.0, -3.0], [54.0, 13.0, 156.0, -22.0],
                       [-13.0, -3.0, -22.0, 4.0]])
_TORSION_K = np.array([[1.0, -1.0], [-1.0, 1.0]])
_TORSION_M = np.array([[2.0, 1.0], [1.0, 2.0]])
# Local DOFs (w, w_x, w_y at end a, then at end b): where each kind of member bends and twists.
_GIRDER_DOFS = (np.array([0, 1, 3, 4]), np.array([2, 5]))
_CROSS_DOFS = (np.array([0, 2, 3, 5]), np.array([1, 4]))
_DIRECTIONS = ("vertical", "slope", "twist")


@partial(jax.tree_util.register_dataclass, data_fields=["stiffness"], meta_fields=["girder", "position", "rigid"])
@dataclasses.dataclass(frozen=True)
class DeckSupport:
    """A support under girder ``girder`` at station ``position`` (m from the start, or ``"end"``).

    ``rigid`` holds, for (vertical w, slope w_x, twist w_y), whether that
    direction is fixed exactly; ``stiffness`` (3,) the springs (N/m, N·m/rad,
    N·m/rad) of the others. Build it with ``pinned``, ``fork``, ``fixed`` or
    ``spring``. Supports sit on nodes (stations).
    """

    girder: int
    position: float | str
    rigid: tuple[bool, bool, bool]
    stiffness: Float[Array, " 3"]

    @classmethod
    def pinned(cls, girder: int, position) -> "DeckSupport":
        """Deflection fixed; both rotations free (a bearing under one girder of several)."""
        return cls(girder, _position(position), (True, False, False), jnp.zeros(3))

    @classmethod
    def fork(cls, girder: int, position) -> "DeckSupport":
        """Deflection and twist fixed, bending slope free: the end of a single girder held against torsion."""
        return cls(girder, _position(position), (True, False, True), jnp.zeros(3))

    @classmethod
    def fixed(cls, girder: int, position) -> "DeckSupport":
        """Deflection and both rotations fixed (clamped)."""
        return cls(girder, _position(position), (True, True, True), jnp.zeros(3))

    @classmethod
    def spring(cls, girder: int, position, vertical: float = 0.0, slope: float = 0.0, twist: float = 0.0
               ) -> "DeckSupport":
        """Elastic support: vertical (N/m), bending-slope and twist (N·m/rad) springs."""
        for name, k in zip(_DIRECTIONS, (vertical, slope, twist)):
            v.check_nonnegative(f"DeckSupport.{name}", k)
        return cls(girder, _position(position), (False, False, False), v.as_float(jnp.stack(
            [v.as_float(vertical), v.as_float(slope), v.as_float(twist)])))


def _position(position):
    if isinstance(position, str):
        if position not in ("start", "end"):
            raise ValueError(f"supports: position must be a number (m), 'start' or 'end', got {position!r}")
        return position
    return float(position)


_KINDS = {"pinned": DeckSupport.pinned, "fork": DeckSupport.fork, "fixed": DeckSupport.fixed}


def _member_matrices(le, ei, gj, mass, polar, dofs):
    """(n, 6, 6) stiffness and mass of members of lengths ``le`` (n,) on the local DOFs ``dofs``."""
    bend, twist = dofs
    one = jnp.ones_like(le)
    s = jnp.stack([one, le, one, le], axis=-1)
    ss = s[:, :, None] * s[:, None, :]
    kb = ei[:, None, None] * _BENDING_K * ss / le[:, None, None] ** 3
    mb = mass[:, None, None] * _BENDING_M * ss * le[:, None, None] / 420.0
    kt = (gj / le)[:, None, None] * _TORSION_K
    mt = (polar * le / 6.0)[:, None, None] * _TORSION_M
    zero = jnp.zeros((le.shape[0], 6, 6), le.dtype)
    k = zero.at[:, bend[:, None], bend[None, :]].set(kb).at[:, twist[:, None], twist[None, :]].set(kt)
    m = zero.at[:, bend[:, None], bend[None, :]].set(mb).at[:, twist[:, None], twist[None, :]].set(mt)
    return k, m


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["length", "girder_y", "flexural_rigidity", "torsional_rigidity", "mass_per_length",
                 "torsional_inertia", "damping_ratio", "stiffness_factors", "supports"],
    meta_fields=["n_girders", "n_elements", "cross_stations", "support_nodes", "damping_modes"],
)
@dataclasses.dataclass(frozen=True)
class Grillage:
    """A deck of ``n_girders`` longitudinal girders and transverse members (module docstring).

    Fields (SI), per member (``(n_members,)``, girders first): ``flexural_rigidity``
    EI (N·m²), ``torsional_rigidity`` GJ (N·m²), ``mass_per_length`` (kg/m),
    ``torsional_inertia`` ρI_p, the mass moment of inertia per length about
    the member's axis (kg·m). ``length`` the span (m); ``girder_y``
    (n_girders,) the girder lines (m, ascending); ``damping_ratio`` ξ of the
    Rayleigh damping fitted to the undamaged modes ``damping_modes`` (1-based);
    ``stiffness_factors`` (n_members,) the damage, EI multipliers in (0, 1];
    ``supports`` a tuple of ``DeckSupport``. Static: ``n_girders``,
    ``n_elements`` per girder, ``cross_stations`` (station indices with
    transverse members), ``support_nodes`` (each support's node).

    Build it with ``uniform`` or ``from_members``, which validate.
    """

    length: Float[Array, ""]
    girder_y: Float[Array, " n_girders"]
    flexural_rigidity: Float[Array, " n_members"]
    torsional_rigidity: Float[Array, " n_members"]
    mass_per_length: Float[Array, " n_members"]
    torsional_inertia: Float[Array, " n_members"]
    damping_ratio: Float[Array, ""]
    stiffness_factors: Float[Array, " n_members"]
    supports: tuple[DeckSupport, ...]
    n_girders: int
    n_elements: int
    cross_stations: tuple[int, ...]
    support_nodes: tuple[int, ...]
    damping_modes: tuple[int, int]

    # ------------------------------------------------------------------ build
    @classmethod
    def from_members(cls, length, girder_y, n_elements: int, flexural_rigidity, torsional_rigidity, mass_per_length,
                     torsional_inertia, cross_stations=(), damping_ratio=0.0, damping_modes=(1, 2),
                     supports="pinned") -> "Grillage":
        """A grillage from per-member arrays ``(n_members,)`` (or scalars for all members).

        ``cross_stations``: station indices (0 … n_elements) that carry a
        transverse member between each pair of neighbouring girders.
        ``supports``: ``"pinned"``, ``"fork"`` or ``"fixed"`` under every
        girder at both ends, or a sequence of ``DeckSupport``.
        """
        n_el = v.check_int("n_elements", n_elements, 1)
        y = v.as_float(girder_y)
        if y.ndim != 1 or y.shape[0] < 1:
            raise ValueError(f"girder_y: must be a 1-D array of girder positions (m), got shape {y.shape}")
        n_g = y.shape[0]
        if v.is_concrete(y) and not np.all(np.diff(np.asarray(y)) > 0):
            raise ValueError(f"girder_y: girder lines must be strictly ascending, got {np.asarray(y).tolist()}")
        stations = _cross_stations(cross_stations, n_el, n_g)
        n_m = n_g * n_el + len(stations) * (n_g - 1)
        fields = [jnp.broadcast_to(v.as_float(a), (n_m,)) for a in
                  (flexural_rigidity, torsional_rigidity, mass_per_length, torsional_inertia)]
        names = ("flexural_rigidity", "torsional_rigidity", "mass_per_length", "torsional_inertia")
        for name, a in zip(names, fields):
            v.check_shape(name, a, (n_m,))
        _check_member_fields(dict(zip(names, fields)), n_g * n_el)
        v.check_positive("length", length)
        v.check_range("damping_ratio", damping_ratio, 0.0, 1.0, high_open=True)
        modes = _damping_modes(damping_modes)
        supports = _supports(supports, n_g)
        nodes = tuple(_support_node(s, length, n_el, n_g) for s in supports)
        grillage = cls(v.as_float(length), y, *fields, v.as_float(damping_ratio), jnp.ones(n_m, fields[0].dtype),
                       supports, n_g, n_el, stations, nodes, modes)
        if v.is_concrete(grillage):
            grillage._check_stable()
        return grillage

    @classmethod
    def uniform(cls, length, n_girders: int, girder_spacing, n_elements: int, flexural_rigidity, torsional_rigidity,
                mass_per_length, torsional_inertia, cross_flexural_rigidity, cross_torsional_rigidity,
                cross_mass_per_length=0.0, cross_torsional_inertia=0.0, cross_spacing=None, damping_ratio=0.0,
                damping_modes=(1, 2), supports="pinned") -> "Grillage":
        """Equal girders at equal ``girder_spacing`` (m), centred on y = 0.

        Girder fields as in ``from_members`` (EI, GJ in N·m², mass in kg/m,
        ρI_p in kg·m); the ``cross_`` ones are each transverse member's.
        Transverse members sit at every station (``cross_spacing=None``) or
        at every multiple of ``cross_spacing`` (m) along the span, which
        must be a multiple of the element length.
        """
        n_g = v.check_int("n_girders", n_girders, 1)
        n_el = v.check_int("n_elements", n_elements, 1)
        if n_g > 1:
            v.check_positive("girder_spacing", girder_spacing)
        y = (jnp.arange(n_g) - 0.5 * (n_g - 1)) * v.as_float(girder_spacing)
        stations = _stations_at_spacing(cross_spacing, length, n_el) if n_g > 1 else ()
        n_girder_members, n_cross = n_g * n_el, len(stations) * (n_g - 1)

        def per_member(girder_value, cross_value):
            return jnp.concatenate([jnp.full((n_girder_members,), v.as_float(girder_value)),
                                    jnp.full((n_cross,), v.as_float(cross_value))])

        return cls.from_members(
            length, y, n_el, per_member(flexural_rigidity, cross_flexural_rigidity),
            per_member(torsional_rigidity, cross_torsional_rigidity),
            per_member(mass_per_length, cross_mass_per_length), per_member(torsional_inertia, cross_torsional_inertia),
            stations, damping_ratio, damping_modes, supports)

    def with_stiffness_factors(self, factors: Float[ArrayLike, " n_members"]) -> "Grillage":
        """The same grillage with each member's EI multiplied by ``factors`` (n_members,) in (0, 1]."""
        f = v.as_float(factors)
        v.check_shape("stiffness_factors", f, (self.n_members,))
        v.check_range("stiffness_factors", f, 0.0, 1.0, low_open=True)
        return dataclasses.replace(self, stiffness_factors=f)

    def zone_factors(self, girder: int, start, end, loss) -> Float[Array, " n_members"]:
        """Factors for an EI loss ``loss`` ∈ [0, 1) of girder ``girder`` over [start, end] (m).

        Each of its elements loses ``loss·(overlap/element length)``; every
        other member keeps 1. Returns ``(n_members,)``.
        """
        v.check_int("girder", girder, 0)
        if girder >= self.n_girders:
            raise ValueError(f"girder: must lie in [0, {self.n_girders - 1}], got {girder}")
        v.check_range("loss", loss, 0.0, 1.0, high_open=True)
        L = v.concrete_float(self.length)
        if L is not None and v.is_concrete((start, end)) and not (0.0 <= float(start) < float(end) <= L):
            raise ValueError(f"start/end: need 0 <= start < end <= {L:g} m, got start={start!r}, end={end!r}")
        x = self.station_positions
        overlap = jnp.clip(jnp.minimum(x[1:], end) - jnp.maximum(x[:-1], start), 0.0, None)
        girder_factors = 1.0 - loss * overlap / self.element_length
        return jnp.ones(self.n_members, girder_factors.dtype).at[
            girder * self.n_elements + jnp.arange(self.n_elements)].set(girder_factors)

    # ------------------------------------------------------------- geometry
    @property
    def n_members(self) -> int:
        return self.n_girder_members + len(self.cross_stations) * (self.n_girders - 1)

    @property
    def n_girder_members(self) -> int:
        """The girders' elements, ``n_girders·n_elements``: the first members, girder by girder (then the
        transverse members)."""
        return self.n_girders * self.n_elements

    @property
    def n_nodes(self) -> int:
        return self.n_girders * (self.n_elements + 1)

    @property
    def n_dof(self) -> int:
        return 3 * self.n_nodes

    @property
    def element_length(self) -> Float[Array, ""]:
        return self.length / self.n_elements

    @property
    def station_positions(self) -> Float[Array, " n_stations"]:
        """(n_elements + 1,) station coordinates x (m)."""
        return jnp.linspace(0.0, 1.0, self.n_elements + 1) * self.length

    @property
    def node_coordinates(self) -> Float[Array, "n_nodes 2"]:
        """(n_nodes, 2) node coordinates (x, y) in m, in node order (girder by girder)."""
        x = jnp.tile(self.station_positions, self.n_girders)
        y = jnp.repeat(self.girder_y, self.n_elements + 1)
        return jnp.stack([x, y], axis=-1)

    @property
    def free_dofs(self) -> Int[np.ndarray, " n_free"]:
        """DOFs left after the rigid support constraints."""
        fixed = {3 * node + d for s, node in zip(self.supports, self.support_nodes) for d in range(3) if s.rigid[d]}
        return np.array([d for d in range(self.n_dof) if d not in fixed], dtype=np.int32)

    def _member_nodes(self) -> Int[np.ndarray, "n_members 2"]:
        n_x = self.n_elements + 1
        girder = np.arange(self.n_girders)[:, None] * n_x + np.arange(self.n_elements)[None, :]
        girder = np.stack([girder.ravel(), girder.ravel() + 1], axis=-1)
        cross = np.array([[j * n_x + i, (j + 1) * n_x + i] for i in self.cross_stations
                          for j in range(self.n_girders - 1)], dtype=np.int64).reshape(-1, 2)
        return np.concatenate([girder, cross])

    def _member_dofs(self) -> Int[np.ndarray, "n_members 6"]:
        nodes = self._member_nodes()
        return (3 * nodes[:, :, None] + np.arange(3)).reshape(-1, 6)

    # ------------------------------------------------------------- matrices
    def _member_matrices(self, flexural_rigidity=None):
        """(n_members, 6, 6) member stiffness and mass; EI defaults to the damaged one."""
        ei = self.flexural_rigidity * self.stiffness_factors if flexural_rigidity is None else flexural_rigidity
        n_g = self.n_girder_members
        spacing = jnp.diff(self.girder_y)
        le = jnp.concatenate([jnp.full((n_g,), self.element_length),
                              jnp.tile(spacing, len(self.cross_stations))]).astype(ei.dtype)
        parts = [_member_matrices(le[sl], ei[sl], self.torsional_rigidity[sl], self.mass_per_length[sl],
                                  self.torsional_inertia[sl], dofs)
                 for sl, dofs in ((slice(0, n_g), _GIRDER_DOFS), (slice(n_g, None), _CROSS_DOFS))]
        return jnp.concatenate([parts[0][0], parts[1][0]]), jnp.concatenate([parts[0][1], parts[1][1]])

    def _assemble(self, member_matrices):
        dofs = self._member_dofs()
        rows = np.broadcast_to(dofs[:, :, None], member_matrices.shape)
        cols = np.broadcast_to(dofs[:, None, :], member_matrices.shape)
        return jnp.zeros((self.n_dof, self.n_dof), member_matrices.dtype).at[rows, cols].add(member_matrices)

    def stiffness_matrix(self, flexural_rigidity: Float[ArrayLike, " n_members"] | None = None
                         ) -> Float[Array, "n_dof n_dof"]:
        """(n_dof, n_dof) global stiffness before the constraints, support springs included."""
        k = self._assemble(self._member_matrices(flexural_rigidity)[0])
        for s, node in zip(self.supports, self.support_nodes):
            springs = jnp.where(jnp.array(s.rigid), 0.0, s.stiffness)
            k = k.at[3 * node + np.arange(3), 3 * node + np.arange(3)].add(springs)
        return k

    def mass_matrix(self) -> Float[Array, "n_dof n_dof"]:
        """(n_dof, n_dof) consistent global mass."""
        return self._assemble(self._member_matrices(self.flexural_rigidity)[1])  # no EI in it: no factors needed

    def _eigen(self, flexural_rigidity=None):
        """ω² (n_free,) ascending and mass-normalised Φ on all DOFs (n_dof, n_free), zero rows where fixed."""
        free = self.free_dofs
        k = self.stiffness_matrix(flexural_rigidity)[np.ix_(free, free)]
        omega2, phi_free = mass_normalised_modes(k, self.mass_matrix()[np.ix_(free, free)])
        return omega2, jnp.zeros((self.n_dof, free.size), phi_free.dtype).at[free].set(phi_free)

    def _station_order(self) -> Int[np.ndarray, "n_stations b"]:
        return station_order(self.n_girders, self.n_elements + 1)

    def _free_at_stations(self) -> Float[np.ndarray, "n_stations b"]:
        """1 at free DOFs, 0 at rigidly constrained ones, in station blocks."""
        free = np.zeros(self.n_dof)
        free[self.free_dofs] = 1.0
        return free[self._station_order()]

    def _stiffness_blocks(self, flexural_rigidity=None) -> StationBlocks:
        """K as station blocks (``vbijax._station_blocks``), support springs included and the rigid
        constraints' rows and columns made the identity's; EI defaults to the damaged one."""
        blocks = assemble(self._member_matrices(flexural_rigidity)[0], self._member_dofs(), self._station_order())
        diag, n_x = blocks.diag, self.n_elements + 1
        for s, node in zip(self.supports, self.support_nodes):
            slots = 3 * (node // n_x) + np.arange(3)
            diag = diag.at[node % n_x, slots, slots].add(jnp.where(jnp.array(s.rigid), 0.0, s.stiffness))
        return constrain(StationBlocks(diag, blocks.upper), self._free_at_stations())

    def _mass_blocks(self) -> StationBlocks:
        """M as station blocks, the rigid constraints' rows and columns made the identity's."""
        blocks = assemble(self._member_matrices(self.flexural_rigidity)[1], self._member_dofs(), self._station_order())
        return constrain(blocks, self._free_at_stations())

    def _check_stable(self) -> None:
        """Raise ``ValueError`` if the undamaged K on the free DOFs is singular (a mechanism), by
        ``least_schur_eigenvalue``, at O(n_x·b³) where an eigensolve costs O(n_dof³)."""
        blocks = _stiffness_program(self)  # one compiled program, not dozens of eager operations
        if least_schur_eigenvalue(np.asarray(blocks.diag), np.asarray(blocks.upper)) > MECHANISM_TOLERANCE:
            return
        held = {s.girder for s in self.supports if s.rigid[0] or float(s.stiffness[0]) > 0.0}
        free = [j for j in range(self.n_girders) if j not in held]
        where = (f"girder line(s) {free} have no vertical support and the transverse members do not carry them"
                 if free else "a rigid-body or twisting mode is left free (pinned supports hold no torsion: "
                              "a single girder needs 'fork' supports)")
        raise ValueError(f"supports: the grillage is a mechanism: {where}; add supports or transverse members")

    # ---------------------------------------------------------- the physics
    def modes(self, n_modes: int | None = None) -> tuple[Float[Array, " n_modes"], Float[Array, "n_dof n_modes"]]:
        """Angular frequencies ω (rad/s, ascending) and mass-normalised mode shapes (n_dof, n_modes)."""
        n = self._check_n_modes(n_modes)
        omega2, phi = _eigen_program(self)
        return jnp.sqrt(jnp.maximum(omega2[:n], 0.0)), phi[:, :n]

    def _modes(self, n_modes: int | None, undamaged=None):
        """``modes`` for the time loop. A few modes of a large grillage (``2n + 8 <`` free DOFs), when the
        undamaged eigenpairs are at hand (``vbijax._beam.undamaged_eigen``), come from subspace
        iteration started from the undamaged modes, as on a beam (``Beam.modes``), by the station
        blocks' solve; otherwise, or with more modes, from the full eigensolve."""
        n = self._check_n_modes(n_modes)
        p = 2 * n + 8
        if undamaged is None or p >= self.free_dofs.size:
            omega2, phi = _eigen_program(self)
        else:
            omega2, phi = self._subspace_modes(n, p, undamaged[1])
        return jnp.sqrt(jnp.maximum(omega2[:n], 0.0)), phi[:, :n]

    def _subspace_modes(self, n: int, p: int, phi0):
        """The ``n`` lowest eigenpairs from ``SUBSPACE_STEPS`` steps of subspace iteration ``K X = M Φ``
        on ``p`` vectors started from ``phi0`` (n_dof, ≥ p), each with a Rayleigh–Ritz solve on
        ``span X`` (Bathe 1996, §11.6): ``Xᵀ K X = Xᵀ M Φ`` needs no product by K."""
        order = self._station_order()
        stiffness, mass = self._stiffness_blocks(), self._mass_blocks()
        vectors = phi0[:, :p][order]
        for _ in range(SUBSPACE_STEPS):
            y = multiply(mass, vectors)
            x = solve(stiffness, y)
            kr = jnp.einsum("sbi,sbj->ij", x, y)
            mr = jnp.einsum("sbi,sbj->ij", x, multiply(mass, x))
            omega2, coefficients = rayleigh_ritz(kr, mr, p)
            vectors = jnp.einsum("sbi,ij->sbj", x, coefficients)
        return omega2[:n], from_stations(vectors[:, :, :n], order)

    def _check_n_modes(self, n_modes) -> int:
        n_free = self.free_dofs.size
        if n_modes is None:
            return n_free
        v.check_int("n_modes", n_modes, 1)
        if n_modes > n_free:
            raise ValueError(f"n_modes: must be <= {n_free} (free DOFs), got {n_modes}")
        return n_modes

    def natural_frequencies(self, n_modes: int | None = None) -> Float[Array, " n_modes"]:
        """First ``n_modes`` natural frequencies in Hz, ascending."""
        return self.modes(n_modes)[0] / (2.0 * math.pi)

    def weights(self, x: Float[ArrayLike, " n_points"], y: Float[ArrayLike, " n_points"]):
        """The deck rule's (DOF indices, weights) at points (x, y) (m): ``_deck_field`` with slopes."""
        return deck_weights(self.station_positions, self.girder_y, x, y, slopes=True)

    def mode_shapes(self, x: Float[ArrayLike, " n_points"], y: Float[ArrayLike, " n_points"],
                    n_modes: int | None = None) -> Float[Array, "n_points n_modes"]:
        """Mass-normalised mode shapes at points (x, y) (m): ``(n_points, n_modes)``."""
        n = self._check_n_modes(n_modes)
        return _shapes_program(self, jnp.atleast_1d(v.as_float(x)), jnp.atleast_1d(v.as_float(y)))[:, :n]

    def rayleigh_coefficients(self) -> tuple[Float[Array, ""], Float[Array, ""]]:
        """(α_R, β_R) of ``C = α_R M + β_R K`` from ξ at the undamaged modes ``damping_modes``."""
        return self._rayleigh_coefficients(undamaged_eigen(self))

    def _rayleigh_coefficients(self, undamaged=None):
        """``rayleigh_coefficients``; ``undamaged``: ``vbijax._beam.undamaged_eigen`` of this grillage, when
        at hand (else solved here: its EI, mass or geometry are traced)."""
        omega2, _ = self._eigen(self.flexural_rigidity) if undamaged is None else undamaged
        omega = jnp.sqrt(omega2)
        a, b = self.damping_modes
        return rayleigh_coefficients(self.damping_ratio, omega[a - 1], omega[b - 1])

    def to_modal_bridge(self, n_modes: int | None = None) -> ModalBridge:
        """The grillage's first ``n_modes`` (default all) as a ``ModalBridge``: the same modes, node slopes
        and deck rule, and per mode the Rayleigh ratio ξ_k = α_R/(2ω_k) + β_R ω_k/2."""
        omega, phi = self.modes(n_modes)
        alpha, beta = self.rayleigh_coefficients()
        return ModalBridge.from_nodes(np.asarray(self.node_coordinates), phi[0::3], omega / (2.0 * math.pi),
                                      alpha / (2.0 * omega) + 0.5 * beta * omega, phi[1::3], phi[2::3])

    def static_deflection(self, load_x, load_y, force, x: Float[ArrayLike, " n_points"],
                          y: Float[ArrayLike, " n_points"]) -> Float[Array, " n_points"]:
        """Deflection (m, up positive) at points (x, y) under a downward point ``force`` (N) at (load_x, load_y).

        ``K d = −Nᵀ F`` on the free DOFs, the load spread by the deck rule's transpose.
        """
        return _static_program(self, v.as_float(load_x), v.as_float(load_y), v.as_float(force),
                               jnp.atleast_1d(v.as_float(x)), jnp.atleast_1d(v.as_float(y)))

    def _static_deflection(self, load_x, load_y, force, x, y):
        free = self.free_dofs
        f = spread(-jnp.atleast_1d(force), *self.weights(load_x, load_y), self.n_dof)
        d = jnp.zeros(self.n_dof, f.dtype).at[free].set(
            jnp.linalg.solve(self.stiffness_matrix()[np.ix_(free, free)], f[free]))
        return evaluate(d[:, None], *self.weights(x, y))[:, 0]


# One compiled program per grillage layout (its static fields): eager, the assembly would run op by op.
_eigen_program = jax.jit(lambda g: g._eigen())
_stiffness_program = jax.jit(lambda g: g._stiffness_blocks(g.flexural_rigidity))
_static_program = jax.jit(lambda g, *args: g._static_deflection(*args))
_shapes_program = jax.jit(lambda g, x, y: evaluate(g._eigen()[1], *g.weights(x, y)))


def _check_member_fields(fields: dict, n_girder_members: int) -> None:
    """EI, GJ > 0 for every member; mass and ρI_p > 0 on girders (the mass must be positive definite), ≥ 0 on
    transverse members (their mass is often counted in the girders')."""
    for name, a in fields.items():
        if name in ("flexural_rigidity", "torsional_rigidity"):
            v.check_positive(name, a)
        else:
            v.check_positive(f"{name} (girders)", a[:n_girder_members])
            v.check_nonnegative(f"{name} (transverse members)", a[n_girder_members:])


def _cross_stations(stations, n_el: int, n_g: int) -> tuple[int, ...]:
    out = tuple(sorted({v.check_int("cross_stations", s, 0) for s in stations}))
    if out and out[-1] > n_el:
        raise ValueError(f"cross_stations: station indices must lie in [0, {n_el}], got {list(out)}")
    if out and n_g < 2:
        raise ValueError("cross_stations: a single girder has no transverse members; give ()")
    return out


def _stations_at_spacing(spacing, length, n_el: int) -> tuple[int, ...]:
    if spacing is None:
        return tuple(range(n_el + 1))
    v.check_positive("cross_spacing", spacing)
    L = v.concrete_float(length)
    if L is None:
        raise ValueError("cross_spacing: needs a concrete length (the transverse stations are static)")
    le = L / n_el
    if not v.isclose_to_grid(float(spacing), le):
        raise ValueError(f"cross_spacing: must be a multiple of the element length {le:g} m, got {spacing!r}")
    step = int(round(float(spacing) / le))
    return tuple(range(0, n_el + 1, step))


def _damping_modes(modes) -> tuple[int, int]:
    if len(modes) != 2:
        raise ValueError(f"damping_modes: must be two 1-based mode numbers, got {modes!r}")
    a, b = (v.check_int("damping_modes", m, 1) for m in modes)
    return a, b


def _supports(supports, n_g: int) -> tuple[DeckSupport, ...]:
    if isinstance(supports, str):
        if supports not in _KINDS:
            raise ValueError(f"supports: unknown kind {supports!r}; allowed: {sorted(_KINDS)} or DeckSupport list")
        return tuple(_KINDS[supports](j, end) for j in range(n_g) for end in ("start", "end"))
    out = tuple(supports)
    if not out:
        raise ValueError("supports: at least one support is needed")
    for s in out:
        if not isinstance(s, DeckSupport):
            raise ValueError(f"supports: each entry must be a vb.DeckSupport, got {s!r}")
        if not 0 <= s.girder < n_g:
            raise ValueError(f"supports: girder must lie in [0, {n_g - 1}], got {s.girder}")
    return out


def _support_node(s: DeckSupport, length, n_el: int, n_g: int) -> int:
    if s.position in ("start", "end"):
        station = 0 if s.position == "start" else n_el
    else:
        L = v.concrete_float(length)
        if L is None:
            raise ValueError("supports: positions other than 'start'/'end' need a concrete length")
        pos, le = float(s.position), L / n_el
        if not (math.isfinite(pos) and 0.0 <= pos <= L and v.isclose_to_grid(pos, le)):
            raise ValueError(f"supports: position must be a station in [0, {L:g}] m (multiples of {le:g} m), "
                             f"got {pos!r}")
        station = int(round(pos / le))
    return s.girder * (n_el + 1) + station
