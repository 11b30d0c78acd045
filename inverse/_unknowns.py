"""Unknowns besides the damage: vehicle parameters and the road profile.

Both are estimated jointly with the damage, each with a Gaussian prior, and
both are parametrised in *whitened* variables (prior = ½‖·‖²) so that the
optimiser sees unknowns of comparable scale:

* vehicle: ``p_j = p̄_j·exp(s·η_j)`` for the selected fields (masses,
  inertias, stiffnesses) with nominal values ``p̄`` and relative prior
  standard deviation ``s`` ("known to ±10 %" → s = 0.1), ``η ~ N(0, 1)``;
* road: elevations ``r_k`` (m) at stations ``x_k`` spaced ``Δx`` over the
  whole crossing, a random walk ``r_k = σ₀·λ + σ_Δ·Σ_{j<k} ρ_j`` with
  ``ρ, λ ~ N(0, 1)``. A random walk with increments of variance ``q·Δx``
  has the one-sided PSD ``G_d(n) = q/(2π² n²)``, which is ISO 8608's
  ``G_d(n₀)(n/n₀)^(−2)`` for ``q = 2π² n₀² G_d(n₀)``: the prior is the
  road class itself. The level σ₀ (which the vehicle hardly sees) gets a
  weak prior.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

import vbijax as vb

_ESTIMABLE = ("mass", "inertia", "stiffness", "damping")


@dataclasses.dataclass(frozen=True)
class VehicleEstimate:
    """Jointly estimate vehicle fields ``names`` with a log-normal prior of relative std ``prior_std``.

    ``names``: dataclass fields of the vehicle holding a mass, inertia,
    stiffness or damping (e.g. ``("body_mass", "front_tyre_stiffness")``);
    each must be a positive scalar. The nominal values are those of the
    vehicle passed to ``inverse.identify``. Passes that share the same
    vehicle object share the estimated values.
    """

    names: tuple
    prior_std: float = 0.1

    def __post_init__(self):
        names = self.names
        if isinstance(names, str) or not names or not all(isinstance(n, str) for n in names):
            raise ValueError(f"VehicleEstimate.names: must be a non-empty sequence of field names, got {names!r}")
        if len(set(names)) != len(names):
            raise ValueError(f"VehicleEstimate.names: duplicate names in {names!r}")
        object.__setattr__(self, "names", tuple(names))
        s = self.prior_std
        if not (isinstance(s, (int, float)) and math.isfinite(s) and 0 < s <= 1):
            raise ValueError(f"VehicleEstimate.prior_std: must lie in (0, 1] (relative std), got {s!r}")

    def nominal(self, vehicle) -> np.ndarray:
        """(n_names,) nominal values, checked: fields of ``vehicle``, scalar, > 0."""
        if not dataclasses.is_dataclass(vehicle):
            raise ValueError(f"vehicle_estimate: the vehicle {type(vehicle).__name__} is not a dataclass")
        fields = [f.name for f in dataclasses.fields(vehicle)]
        allowed = tuple(f for f in fields if any(k in f for k in _ESTIMABLE))
        out = []
        for n in self.names:
            if n not in allowed:
                raise ValueError(f"VehicleEstimate.names: {n!r} is not an estimable field of "
                                 f"{type(vehicle).__name__}; allowed: {allowed}")
            val = np.asarray(getattr(vehicle, n), float)
            if val.ndim != 0 or not (np.isfinite(val) and val > 0):
                raise ValueError(f"VehicleEstimate.names: {type(vehicle).__name__}.{n} = {val!r} must be a scalar "
                                 "> 0 (a relative estimate needs a positive nominal value)")
            out.append(float(val))
        return np.asarray(out)

    def values(self, nominal, eta):
        """The estimated fields ``nominal·exp(prior_std·eta)`` in their units (traceable; any leading axes)."""
        return jnp.asarray(nominal) * jnp.exp(self.prior_std * eta)

    def apply(self, vehicle, nominal, eta):
        """The vehicle with ``names`` set to ``values`` (eta (n_names,), traceable)."""
        values = self.values(nominal, eta)
        return dataclasses.replace(vehicle, **{n: values[j] for j, n in enumerate(self.names)})


@dataclasses.dataclass(frozen=True)
class RoadEstimate:
    """Jointly estimate the road profile as elevations every ``spacing`` m (module docstring).

    ``road_class`` (ISO 8608 A–H) or ``gd`` (G_d(n₀) in m³ at ``n0`` = 0.1
    cycles/m) set the random-walk prior; ``level_std`` (m) the prior of the
    mean level. ``start``/``end`` (m) default to the stretch the axles cover
    during the crossing, from the last axle at t = 0 to the first axle when
    the last one leaves the span. ``spacing`` (default 0.125 m) by measured
    accuracy: under a class A road at a 1 mg floor the true road's best fit
    on 0.25 m stations leaves χ²/datum 31 and 16 on bounce and pitch, on
    0.125 m stations 0.15 and 0.13 (``benchmarks/model_step.py``).
    """

    spacing: float = 0.125
    road_class: str = "A"
    gd: float | None = None
    n0: float = 0.1
    level_std: float = 0.01
    start: float | None = None
    end: float | None = None

    def __post_init__(self):
        for name in ("spacing", "n0", "level_std"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ValueError(f"RoadEstimate.{name}: must be a finite number > 0, got {x!r}")
        if not isinstance(self.road_class, str) or self.road_class.upper() not in vb.ISO8608_GD:
            raise ValueError(f"RoadEstimate.road_class: must be one of A–H, got {self.road_class!r}")
        if self.gd is not None and not (isinstance(self.gd, (int, float)) and math.isfinite(self.gd) and self.gd > 0):
            raise ValueError(f"RoadEstimate.gd: must be a finite number > 0 (m³), got {self.gd!r}")

    @property
    def increment_std(self) -> float:
        """σ_Δ = √(q·Δx), q = 2π² n₀² G_d(n₀) (m)."""
        gd = vb.ISO8608_GD[self.road_class.upper()] if self.gd is None else float(self.gd)
        return math.sqrt(2.0 * math.pi**2 * self.n0**2 * gd * self.spacing)

    def stations(self, beam_length: float, max_offset: float) -> np.ndarray:
        """(n,) stations x_k (m), spacing ``spacing``, covering [start, end]."""
        lo = -max_offset if self.start is None else float(self.start)
        hi = beam_length + max_offset if self.end is None else float(self.end)
        if not hi > lo:
            raise ValueError(f"RoadEstimate.start/end: need start < end, got [{lo:g}, {hi:g}] m")
        n = int(math.ceil((hi - lo) / self.spacing - 1e-9)) + 1
        return lo + self.spacing * np.arange(n)

    def elevation(self, params):
        """Elevations (n,) m from the whitened ``params`` (n,): level λ then increments ρ."""
        inc = jnp.concatenate([jnp.zeros(1, params.dtype), jnp.cumsum(params[1:])])
        return self.level_std * params[0] + self.increment_std * inc

    def profile(self, stations, params) -> vb.Profile:
        """The estimated road as a ``vbijax.Profile``."""
        return vb.Profile(stations, self.elevation(params))

    def whiten(self, elevation) -> np.ndarray:
        """Inverse of ``elevation`` with the level set to the first elevation."""
        e = np.asarray(elevation, float)
        return np.concatenate([[e[0] / self.level_std], np.diff(e) / self.increment_std])
