"""What a run keeps: ``SaveAt``, one output specification for ``simulate``, ``vmap`` of it and ``sweep``.

In the spirit of diffrax's ``SaveAt``: the same object says which histories
a single ``vbijax.simulate`` returns, which a ``jax.vmap`` of it returns per
scenario, and which channels ``vbijax.sweep`` stores, so the three run the
same program. Bridge responses at points are computed inside the time loop;
a run that keeps only channels stores no modal histories.
"""

from __future__ import annotations

import dataclasses
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from . import _validate as v

#: Output channels and what they hold per step (a leading time axis n_t added).
CHANNELS = {
    "vehicle_acceleration": "(n_vehicle_dofs,) m/s², rad/s²",
    "vehicle_velocity": "(n_vehicle_dofs,) m/s, rad/s",
    "vehicle_displacement": "(n_vehicle_dofs,) m, rad, from static equilibrium",
    "contact_force": "(n_axles,) N, compression positive",
    "contact_displacement": "(n_axles,) m, beam deflection + road at each contact point",
    "midspan_acceleration": "() m/s² at x = L/2",
    "midspan_velocity": "() m/s at x = L/2",
    "midspan_displacement": "() m at x = L/2",
    "bridge_acceleration": "(n_points,) m/s² at bridge_points",
    "bridge_velocity": "(n_points,) m/s at bridge_points",
    "bridge_displacement": "(n_points,) m at bridge_points",
    "bending_moment": "(n_sections,) N·m at sections, sagging positive",
    "shear_force": "(n_sections,) N at sections, V = dM/dx",
}

#: What ``SaveAt.acceleration`` may be (see ``vbijax.simulate``).
ACCELERATIONS = ("equilibrium", "algorithmic")


@dataclasses.dataclass(frozen=True, eq=False)
class SaveAt:
    """Which histories a run keeps.

    ``channels``: ``None`` (default) keeps everything, and ``simulate``
    returns a ``Result``; a tuple of ``CHANNELS`` names keeps only those,
    and ``simulate`` returns ``{name: (n_t, …)}`` plus ``"t"`` (``sweep``
    needs channels; it stores them per scenario). ``bridge_points`` (m, in
    [0, L]; on a deck, (x, y) pairs): positions whose deflection, velocity and acceleration are
    computed inside the time loop (``Result.bridge_*_at_points``, the
    ``bridge_*`` channels); may be traced (``vmap``/``grad`` over them).
    ``sections`` (m, in [0, L]; on a grillage, (x, y) pairs on its girder
    lines): stations whose bending moment (N·m, sagging positive) and shear
    force (N, dM/dx; a grillage's: that girder's) are computed inside the
    time loop (``Result.bending_moment``/``shear_force``, the channels of
    those names; ``vbijax._section_forces``).
    ``acceleration``: ``"equilibrium"`` (default), the accelerations in
    equilibrium at each output time, ``M⁻¹(F − C v − K u)``, second order in
    Δt; or ``"algorithmic"``, the HHT acceleration variable (what Abaqus
    reports), which for α < 0 satisfies the equation of motion at t + αΔt and
    is first order. They coincide for Newmark.

    Not a pytree: pass it by closure (``jax.vmap(lambda f: simulate(...,
    saveat=SaveAt(...)))``), and build it inside the traced function when
    the points are traced.
    """

    channels: tuple[str, ...] | None = None
    bridge_points: Float[ArrayLike, " n_points"] = ()
    acceleration: str = "equilibrium"
    sections: Float[ArrayLike, " n_sections"] = ()

    def __post_init__(self):
        if self.acceleration not in ACCELERATIONS:
            raise ValueError(f"saveat.acceleration: must be one of {ACCELERATIONS}, got {self.acceleration!r}")
        if self.channels is not None:
            _check_channels(self.channels)
            object.__setattr__(self, "channels", tuple(self.channels))
        points = self.bridge_points
        if v.is_concrete(points):
            pts = np.asarray(points, dtype=float)
            if pts.ndim > 2 or (pts.ndim == 2 and pts.shape[1] != 2):
                raise ValueError("saveat.bridge_points: must be a sequence of positions x (m), or of (x, y) pairs "
                                 f"on a deck, got shape {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise ValueError("saveat.bridge_points: must be finite positions (m), "
                                 f"got {np.atleast_1d(pts).tolist()}")
            object.__setattr__(self, "bridge_points", _as_tuple(pts))
        if v.is_concrete(self.sections):
            sec = np.atleast_1d(np.asarray(self.sections, dtype=float))
            if not (sec.ndim == 1 or (sec.ndim == 2 and sec.shape[1] == 2)) or not np.all(np.isfinite(sec)):
                raise ValueError("saveat.sections: must be a sequence of finite stations x (m), or of (x, y) pairs "
                                 f"on a deck's girder lines, got {np.asarray(self.sections).tolist()!r}")
            object.__setattr__(self, "sections", _as_tuple(sec))
        if self.channels is not None and {"bending_moment", "shear_force"} & set(self.channels) \
                and np.shape(self.sections) in ((0,), ()):
            raise ValueError("saveat.sections: give stations (m) for the bending_moment and shear_force channels")
        if self.channels is not None and any(c.startswith("bridge_") for c in self.channels) \
                and np.shape(self.bridge_points)[-1:] in ((0,), ()):
            raise ValueError("saveat.bridge_points: give positions (m) for the bridge_* channels")

    @property
    def midspan_first(self) -> bool:
        """Whether the run computes the midspan before ``bridge_points`` (for ``midspan_*`` channels)."""
        return self.channels is not None and any(c.startswith("midspan_") for c in self.channels)

    def points(self, length: Float[ArrayLike, ""]) -> Float[ArrayLike, " n"]:
        """The positions (m) the time loop computes: ``[L/2, *bridge_points]`` when a ``midspan_*``
        channel is kept, else ``bridge_points``."""
        if not self.midspan_first:
            return self.bridge_points
        # NumPy on concrete values: a JAX op would stage them inside a caller's jit.
        xp = np if v.is_concrete((length, self.bridge_points)) else jnp
        pts = xp.atleast_1d(xp.asarray(self.bridge_points, dtype=float))
        return xp.concatenate([xp.atleast_1d(xp.asarray(length, dtype=float) / 2), pts])


def _as_tuple(positions: np.ndarray) -> tuple:
    """Checked positions as a hashable tuple: floats x for a scalar or (n,), (x, y) pairs for (n, 2)."""
    if positions.ndim < 2:
        return tuple(float(x) for x in np.atleast_1d(positions))
    return tuple((float(x), float(y)) for x, y in positions)


def _check_channels(channels) -> None:
    if isinstance(channels, str) or not all(isinstance(c, str) for c in channels):
        raise ValueError(f"saveat.channels: must be a tuple of channel names or None, got {channels!r}")
    if not channels:
        raise ValueError("saveat.channels: name at least one channel (or None for everything)")
    for name in channels:
        if name not in CHANNELS:
            raise ValueError(f"saveat.channels: unknown channel {name!r}; allowed: {', '.join(CHANNELS)}")
    if len(set(channels)) != len(channels):
        raise ValueError(f"saveat.channels: channels repeated in {tuple(channels)!r}")


def select_channels(result, channels, midspan_first: bool) -> dict:
    """``{name: (n_t, …)}`` for each of ``channels`` and ``"t"``, from a ``Result`` whose points are
    ``[L/2, *bridge_points]`` (``midspan_first``) or ``bridge_points``."""
    return {"t": result.t, **{name: _channel(result, name, midspan_first) for name in channels}}


def _channel(res, name: str, midspan_first: bool):
    """The history of channel ``name`` of a ``Result`` whose points are ``SaveAt.points``."""
    if not name.startswith(("midspan_", "bridge_")):
        return getattr(res, name)
    field, quantity = name.split("_")
    at_points = getattr(res, f"bridge_{quantity}_at_points")
    if field == "midspan":
        return at_points[:, 0]
    return at_points[:, 1:] if midspan_first else at_points
