"""Scenario files: one simulated crossing described in TOML, validated before anything runs.

A scenario holds the beam (geometry, material, supports, damping, damage), the
vehicle(s) (a built-in type and its parameters, or M/C/K matrices), the road
(smooth, ISO 8608 class and seed, or a profile file), the motion (speed,
acceleration, approach), the time step, integrator, contact law and the bridge
positions to report. ``docs/scenario-files.md`` documents every key with its unit.

The file is read with the standard library's ``tomllib``, which parses
data and never evaluates code. Validation runs in three stages so that a
mistake costs nothing: (1) pure-Python checks of every key (type, range,
unknown keys with a did-you-mean hint); (2) a resource estimate (time steps,
memory) against the memory available; (3) construction of the vbijax
objects, whose own checks (a beam that is a mechanism, an indefinite vehicle
mass) are reported under the key of the table they came from. Every failure
is a ``ScenarioError`` (a ``ValueError``) whose message starts with the
key path, e.g. ``vehicle.front_tyre_stiffness: must be > 0, got -3``.

A sweep file is a scenario file with a ``[sweep]`` table (damage locations ×
severities × speeds × road seeds): ``load_sweep_file`` validates it into
a ``SweepPlan`` for ``vbijax.sweep``, checking the memory of a chunk
and suggesting a chunk size that fits.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import hashlib
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._vehicle import axle_travel, exit_time, step_count

#: Largest beam accepted: the modal analysis is a dense eigenproblem, O(n_elements³).
MAX_ELEMENTS = 2000
#: Largest ISO 8608 road: samples along x and spectral lines (the harmonic sum costs their product).
MAX_ROAD_SAMPLES = 2_000_000
MAX_ROAD_FREQUENCIES = 100_000
#: Largest road profile file read (bytes).
MAX_PROFILE_BYTES = 200 * 2**20
#: A run may use at most this fraction of the memory available.
MEMORY_FRACTION = 0.5

_MISSING = object()


class ScenarioError(ValueError):
    """An invalid scenario. ``key`` is the key path (``vehicle[1].speed``), ``source`` the file."""

    def __init__(self, key: str, message: str, source: str | None = None):
        self.key, self.message, self.source = key, message, source
        text = f"{key}: {message}" if key else message
        super().__init__(f"{source}: {text}" if source else text)


# --------------------------------------------------------------------------- value checks
def _join(path: str, key) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return repr(value) if len(value) <= 60 else repr(value[:57] + "...")
    return _what(value)


def _what(value) -> str:
    """A TOML value described by its type, with the value where it is short."""
    if isinstance(value, bool):
        return f"a boolean ({_fmt(value)})"
    if isinstance(value, int):
        return f"an integer ({value})"
    if isinstance(value, float):
        return f"a float ({_fmt(value)})"
    if isinstance(value, str):
        return f"a string ({_fmt(value)})"
    if isinstance(value, list):
        return f"an array of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, Mapping):
        return "a table"
    return f"a {type(value).__name__} value"  # TOML dates and times


def _bounds(gt=None, ge=None, lt=None, le=None) -> str:
    """``> 0``, ``>= 0``, ``in [-0.5, 0]``, ``in [0, 1)`` ... (empty when unbounded)."""
    lo = (ge, "[") if ge is not None else (gt, "(") if gt is not None else None
    hi = (le, "]") if le is not None else (lt, ")") if lt is not None else None
    if lo and hi:
        return f"in {lo[1]}{lo[0]:g}, {hi[0]:g}{hi[1]}"
    if lo:
        return f"{'>=' if ge is not None else '>'} {lo[0]:g}"
    if hi:
        return f"{'<=' if le is not None else '<'} {hi[0]:g}"
    return ""


def _number(path, value, *, gt=None, ge=None, lt=None, le=None, unit="") -> float:
    u = f" ({unit})" if unit else ""
    rng = _bounds(gt, ge, lt, le)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(path, f"must be a number{u}{' ' + rng if rng else ''}, got {_what(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise ScenarioError(path, f"must be finite{' and ' + rng if rng else ''}, got {_fmt(value)}")
    if (gt is not None and not x > gt) or (ge is not None and not x >= ge) or \
            (lt is not None and not x < lt) or (le is not None and not x <= le):
        raise ScenarioError(path, f"must be {rng}, got {_fmt(value)}")
    return x


def _integer(path, value, *, ge=None, le=None) -> int:
    rng = _bounds(ge=ge, le=le)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(path, f"must be an integer{' ' + rng if rng else ''}, got {_what(value)}")
    if (ge is not None and value < ge) or (le is not None and value > le):
        raise ScenarioError(path, f"must be an integer {rng}, got {value}")
    return value


def _hint(word: str, allowed) -> str:
    close = difflib.get_close_matches(word, list(allowed), n=1, cutoff=0.6) if isinstance(word, str) else []
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; allowed: {', '.join(sorted(allowed))}"


def _choice(path, value, choices) -> str:
    if not isinstance(value, str):
        raise ScenarioError(path, f"must be a string, one of {', '.join(choices)}; got {_what(value)}")
    if value not in choices:
        raise ScenarioError(path, f"unknown value {value!r}{_hint(value, choices)}")
    return value


class _Table:
    """A TOML table under ``path`` whose keys must all be in ``allowed``."""

    def __init__(self, data, path: str, allowed):
        if not isinstance(data, Mapping):
            raise ScenarioError(path, f"must be a table, got {_what(data)}")
        for key in data:
            if key not in allowed:
                raise ScenarioError(_join(path, key), f"unknown key{_hint(key, allowed)}")
        self.data, self.path = data, path

    def key(self, name) -> str:
        return _join(self.path, name)

    def has(self, name) -> bool:
        return name in self.data

    def _get(self, name, default):
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise ScenarioError(self.key(name), "missing (required)")
        return default

    def number(self, name, default=_MISSING, **bounds):
        value = self._get(name, default)
        return value if value is None and default is None else _number(self.key(name), value, **bounds)

    def integer(self, name, default=_MISSING, **bounds):
        value = self._get(name, default)
        return value if value is None and default is None else _integer(self.key(name), value, **bounds)

    def choice(self, name, choices, default=_MISSING):
        return _choice(self.key(name), self._get(name, default), choices)

    def boolean(self, name, default=_MISSING) -> bool:
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise ScenarioError(self.key(name), f"must be true or false, got {_what(value)}")
        return value

    def string(self, name, default=_MISSING) -> str:
        value = self._get(name, default)
        if not isinstance(value, str):
            raise ScenarioError(self.key(name), f"must be a string, got {_what(value)}")
        return value

    def array(self, name, default=_MISSING, *, min_len=0, max_len=None) -> list:
        value = self._get(name, default)
        if not isinstance(value, list):
            raise ScenarioError(self.key(name), f"must be an array, got {_what(value)}")
        if len(value) < min_len or (max_len is not None and len(value) > max_len):
            want = f"{min_len}" if max_len == min_len else f"at least {min_len}" if max_len is None else \
                f"{min_len} to {max_len}"
            noun = "entry" if (max_len if max_len is not None else min_len) == 1 else "entries"
            raise ScenarioError(self.key(name), f"must hold {want} {noun}, got {len(value)}")
        return value

    def numbers(self, name, default=_MISSING, *, length=None, min_len=1, **bounds) -> list[float]:
        """An array of numbers, each checked against ``bounds`` (errors name ``key[i]``)."""
        items = self.array(name, default, min_len=length if length is not None else min_len, max_len=length)
        return [_number(_join(self.key(name), i), x, **bounds) for i, x in enumerate(items)]

    def number_or_numbers(self, name, default=_MISSING, **bounds):
        value = self._get(name, default)
        if isinstance(value, list):
            if not value:
                raise ScenarioError(self.key(name), "must hold at least 1 entry, got 0")
            return [_number(_join(self.key(name), i), x, **bounds) for i, x in enumerate(value)]
        return _number(self.key(name), value, **bounds)


def _typed(data, path, kinds: Mapping[str, tuple], default_type=None):
    """Read ``type`` first, then check the table's keys against those of that type."""
    if not isinstance(data, Mapping):
        raise ScenarioError(path, f"must be a table, got {_what(data)}")
    if "type" not in data and default_type is None:
        raise ScenarioError(_join(path, "type"), f"missing (required): one of {', '.join(kinds)}")
    kind = _choice(_join(path, "type"), data.get("type", default_type), tuple(kinds))
    return kind, _Table(data, path, set(kinds[kind]) | {"type"})


# --------------------------------------------------------------------------- schema
#: Vehicle parameters per type: (key, required?, lower bound kind, unit). "pos": > 0, "nonneg": >= 0.
VEHICLE_PARAMETERS = {
    "moving_force": (("force", True, "pos", "N"), ("axle_offsets", False, "nonneg", "m")),
    "sprung_mass": (("mass", True, "pos", "kg"), ("stiffness", True, "pos", "N/m"),
                    ("damping", False, "nonneg", "N s/m")),
    "quarter_car": (("body_mass", True, "pos", "kg"), ("axle_mass", True, "pos", "kg"),
                    ("suspension_stiffness", True, "pos", "N/m"), ("tyre_stiffness", True, "pos", "N/m"),
                    ("suspension_damping", False, "nonneg", "N s/m"), ("tyre_damping", False, "nonneg", "N s/m")),
    "half_car": (("body_mass", True, "pos", "kg"), ("pitch_inertia", True, "pos", "kg m^2"),
                 ("front_axle_mass", True, "pos", "kg"), ("rear_axle_mass", True, "pos", "kg"),
                 ("front_suspension_stiffness", True, "pos", "N/m"), ("rear_suspension_stiffness", True, "pos", "N/m"),
                 ("front_tyre_stiffness", True, "pos", "N/m"), ("rear_tyre_stiffness", True, "pos", "N/m"),
                 ("front_distance", True, "pos", "m"), ("rear_distance", True, "pos", "m"),
                 ("front_suspension_damping", False, "nonneg", "N s/m"),
                 ("rear_suspension_damping", False, "nonneg", "N s/m"),
                 ("front_tyre_damping", False, "nonneg", "N s/m"), ("rear_tyre_damping", False, "nonneg", "N s/m")),
    "linear": (("mass", True, "matrix", "kg, kg m^2"), ("damping", False, "matrix", "N s/m"),
               ("stiffness", True, "matrix", "N/m"), ("contact_matrix", True, "matrix", "-"),
               ("tyre_stiffness", True, "pos", "N/m"), ("tyre_damping", False, "nonneg", "N s/m"),
               ("axle_offsets", True, "nonneg", "m"), ("dof_names", False, "names", "-")),
}
#: Motion keys of each entry of an array of vehicles ([[vehicle]]).
EVENT_KEYS = ("speed", "start", "acceleration")
TOP_KEYS = ("title", "description", "beam", "vehicle", "road", "speed", "acceleration", "approach_length", "dt",
            "duration", "n_modes", "gravity", "precision", "integrator", "contact", "outputs")
BEAM_KEYS = ("length", "E", "I", "mass_per_length", "n_elements", "damping_ratio", "supports", "damage",
             "stiffness_factors")
SUPPORT_KINDS = {"pinned": ("position",), "roller": ("position",), "fixed": ("position",),
                 "spring": ("position", "vertical", "rotational")}
ROAD_KINDS = {
    "smooth": (),
    "iso8608": ("class", "seed", "length", "start", "dx", "gd", "n0", "waviness", "band", "dn", "patch_length"),
    "profile": ("file", "patch_length"),
}
INTEGRATOR_KINDS = {"hht": ("alpha",), "newmark": ("beta", "gamma")}
CONTACT_KINDS = {"linear": (), "smooth": ("smoothing_length", "iterations")}
OUTPUT_KEYS = ("points", "csv")


def _beam_config(data) -> dict:
    t = _Table(data, "beam", BEAM_KEYS)
    cfg = {
        "length": t.number("length", gt=0, unit="m"),
        "E": t.number("E", gt=0, unit="Pa"),
        "I": t.number("I", gt=0, unit="m^4"),
        "mass_per_length": t.number("mass_per_length", gt=0, unit="kg/m"),
        "n_elements": t.integer("n_elements", ge=1, le=MAX_ELEMENTS),
        "damping_ratio": t.number("damping_ratio", 0.0, ge=0, lt=1),
    }
    L, n = cfg["length"], cfg["n_elements"]
    le = L / n
    default_supports = [{"type": "pinned", "position": 0.0}, {"type": "pinned", "position": "end"}]
    supports = []
    for i, raw in enumerate(t.array("supports", default_supports, min_len=1)):
        path = _join("beam.supports", i)
        kind, st = _typed(raw, path, SUPPORT_KINDS)
        pos = st._get("position", _MISSING)
        if pos != "end":
            if isinstance(pos, str):
                raise ScenarioError(st.key("position"), f"must be a number (m) in [0, {L:g}] or 'end', got {_fmt(pos)}")
            pos = _number(st.key("position"), pos, ge=0, le=L, unit="m")
            # A rigid support is an exact constraint on a node's DOF; only springs may sit between nodes.
            if kind != "spring" and abs(pos / le - round(pos / le)) > 1e-9 * max(1.0, pos / le):
                raise ScenarioError(st.key("position"), f"a {kind} support must sit on a node (a multiple of "
                                                        f"{le:g} m = length/n_elements), got {pos:g}")
        entry = {"type": kind, "position": pos}
        if kind == "spring":
            entry["vertical"] = st.number("vertical", 0.0, ge=0, unit="N/m")
            entry["rotational"] = st.number("rotational", 0.0, ge=0, unit="N m/rad")
            if entry["vertical"] == 0 and entry["rotational"] == 0:
                raise ScenarioError(path, "a spring support needs vertical > 0 or rotational > 0")
        supports.append(entry)
    cfg["supports"] = supports
    damage = []
    for i, raw in enumerate(t.array("damage", [])):
        zt = _Table(raw, _join("beam.damage", i), ("start", "end", "loss"))
        start = zt.number("start", ge=0, lt=L, unit="m")
        end = zt.number("end", gt=start, le=L, unit="m")
        damage.append({"start": start, "end": end, "loss": zt.number("loss", ge=0, lt=1)})
    cfg["damage"] = damage
    cfg["stiffness_factors"] = (t.numbers("stiffness_factors", length=n, gt=0, le=1)
                                if t.has("stiffness_factors") else None)
    return cfg


def _matrix(path, value, shape=None) -> list[list[float]]:
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise ScenarioError(path, f"must be a matrix (an array of rows, each an array of numbers), got {_what(value)}")
    n_cols = len(value[0])
    for i, row in enumerate(value):
        if len(row) != n_cols:
            raise ScenarioError(_join(path, i), f"must have {n_cols} entries like row 0, got {len(row)}")
    if shape is not None and (len(value), n_cols) != shape:
        raise ScenarioError(path, f"must have shape {shape[0]} x {shape[1]}, got {len(value)} x {n_cols}")
    return [[_number(f"{path}[{i}][{j}]", x) for j, x in enumerate(row)] for i, row in enumerate(value)]


def _linear_vehicle(t: _Table) -> dict:
    mass = _matrix(t.key("mass"), t._get("mass", _MISSING))
    n = len(mass)
    if len(mass[0]) != n:
        raise ScenarioError(t.key("mass"), f"must be square, got {n} x {len(mass[0])}")
    stiffness = _matrix(t.key("stiffness"), t._get("stiffness", _MISSING), (n, n))
    damping = _matrix(t.key("damping"), t._get("damping", [[0.0] * n for _ in range(n)]), (n, n))
    kt = t.numbers("tyre_stiffness", gt=0, unit="N/m")
    na = len(kt)
    cmat = _matrix(t.key("contact_matrix"), t._get("contact_matrix", _MISSING), (na, n))
    ct = t.numbers("tyre_damping", [0.0] * na, length=na, ge=0, unit="N s/m")
    offsets = t.numbers("axle_offsets", length=na, ge=0, unit="m")
    names = t.array("dof_names", [f"dof{i}" for i in range(n)], min_len=n, max_len=n)
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ScenarioError(_join(t.key("dof_names"), i), f"must be a non-empty string, got {_what(name)}")
    m, c, k, lm = (np.array(a) for a in (mass, damping, stiffness, cmat))
    # Symmetric matrices with M > 0 and C, K >= 0, and the vehicle held by its tyres: otherwise the static
    # start or the time stepping has no bounded solution and the run would return NaN or growth.
    for key, a, strict in (("mass", m, True), ("damping", c, False), ("stiffness", k, False)):
        scale = max(np.abs(a).max(), 1e-300)
        if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12 * scale):
            raise ScenarioError(t.key(key), "must be symmetric")
        w = np.linalg.eigvalsh(a).min()
        if (strict and w <= 0) or (not strict and w < -1e-10 * scale):
            raise ScenarioError(t.key(key), f"must be positive {'definite' if strict else 'semi-definite'}, "
                                            f"got smallest eigenvalue {w:g}")
    held = k + lm.T @ (np.array(kt)[:, None] * lm)
    if np.linalg.eigvalsh(held).min() <= 1e-12 * max(np.abs(held).max(), 1e-300):
        raise ScenarioError(t.key("contact_matrix"), "the tyres leave a rigid-body mode of the vehicle free "
                                                     "(stiffness + contact_matrixᵀ·diag(tyre_stiffness)·"
                                                     "contact_matrix is singular)")
    return {"mass": mass, "damping": damping, "stiffness": stiffness, "contact_matrix": cmat, "tyre_stiffness": kt,
            "tyre_damping": ct, "axle_offsets": offsets, "dof_names": list(names)}


def _vehicle_config(data, path: str, with_event: bool) -> dict:
    extra = EVENT_KEYS if with_event else ()
    kinds = {k: tuple(p[0] for p in spec) + extra for k, spec in VEHICLE_PARAMETERS.items()}
    kind, t = _typed(data, path, kinds)
    if kind == "linear":
        cfg = {"type": kind, **_linear_vehicle(t)}
    else:
        cfg = {"type": kind}
        for name, required, bound, unit in VEHICLE_PARAMETERS[kind]:
            bounds = {"gt": 0} if bound == "pos" else {"ge": 0}
            default = _MISSING if required else 0.0
            cfg[name] = (t.number_or_numbers(name, default, unit=unit, **bounds) if kind == "moving_force"
                         else t.number(name, default, unit=unit, **bounds))
        if kind == "moving_force":
            f, o = cfg["force"], cfg["axle_offsets"]
            if isinstance(f, list) and isinstance(o, list) and len(f) != len(o):
                raise ScenarioError(t.key("axle_offsets"), f"must have one entry per force ({len(f)}), got {len(o)}")
    if with_event:
        cfg["speed"] = t.number("speed", gt=0, unit="m/s")
        cfg["start"] = t.number("start", 0.0, unit="m")
        cfg["acceleration"] = t.number("acceleration", 0.0, unit="m/s^2")
    return cfg


def _offsets(cfg) -> list[float]:
    """Axle offsets behind the first axle (m) of a vehicle config."""
    kind = cfg["type"]
    if kind == "moving_force":
        f, o = cfg["force"], cfg["axle_offsets"]
        n = max(len(f) if isinstance(f, list) else 1, len(o) if isinstance(o, list) else 1)
        return list(o) if isinstance(o, list) else [o] * n
    if kind == "half_car":
        return [0.0, cfg["front_distance"] + cfg["rear_distance"]]
    if kind == "linear":
        return list(cfg["axle_offsets"])
    return [0.0]


def _n_dof(cfg) -> int:
    return {"moving_force": 0, "sprung_mass": 1, "quarter_car": 2, "half_car": 4}.get(cfg["type"]) \
        if cfg["type"] != "linear" else len(cfg["mass"])


def _end_time(L: float, events) -> float:
    """Time (s) when the last axle leaves the span, as ``vbijax.simulate`` computes it."""
    t_end = 0.0
    for key, start, speed, acc, offsets in events:
        try:
            t = exit_time(L, start, speed, acc, offsets)
        except ValueError:
            raise ScenarioError(key, f"the vehicle stops before leaving the bridge (acceleration {acc:g} m/s^2, "
                                     f"speed {speed:g} m/s); give a larger value or set duration") from None
        t_end = max(t_end, t)
    return t_end


def _travel(events, t_end: float) -> tuple[float, float]:
    """Range of x (m) that the axles cover over [0, t_end] (the road must cover it)."""
    ranges = [axle_travel(start, speed, acc, offsets, t_end) for _, start, speed, acc, offsets in events]
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


def _road_config(data, travel, base_dir: Path | None) -> tuple[dict, tuple | None]:
    if data is None:
        return {"type": "smooth"}, None
    kind, t = _typed(data, "road", ROAD_KINDS)
    lo, hi = travel
    if kind == "smooth":
        return {"type": "smooth"}, None
    if kind == "profile":
        file = t.string("file")
        x, z, digest = read_profile(file, base_dir, key="road.file")
        if x[0] > lo + 1e-9 or x[-1] < hi - 1e-9:
            raise ScenarioError("road.file", f"the profile covers [{x[0]:g}, {x[-1]:g}] m but the axles travel over "
                                             f"[{lo:g}, {hi:g}] m; extend it")
        cfg = {"type": kind, "file": file, "patch_length": t.number("patch_length", None, gt=0, unit="m")}
        return cfg, (x, z, digest)
    from ._road import ISO8608_GD

    cls = t.string("class", "A")
    if cls.upper() not in ISO8608_GD:
        raise ScenarioError(t.key("class"), f"unknown value {cls!r}; allowed: one of A, B, C, D, E, F, G, H")
    cfg = {"type": kind, "class": cls.upper(), "seed": t.integer("seed", ge=0, le=2**32 - 1)}
    cfg["dx"] = t.number("dx", 0.01, gt=0, unit="m")
    # Defaults cover exactly the axles' path, so a plain [road] table always fits the run.
    cfg["start"] = t.number("start", lo, unit="m")
    if cfg["start"] > lo + 1e-9:
        raise ScenarioError(t.key("start"), f"must be <= {lo:g} m so that the road reaches the rearmost axle at "
                                            f"t = 0, got {cfg['start']:g}")
    need = hi - cfg["start"]
    cfg["length"] = t.number("length", need + cfg["dx"], gt=0, unit="m")
    if cfg["length"] < need - 1e-9:
        raise ScenarioError(t.key("length"), f"must be >= {need:g} m (from road.start = {cfg['start']:g} m to "
                                             f"{hi:g} m, where the front axle ends), got {cfg['length']:g}")
    cfg["gd"] = t.number("gd", None, gt=0, unit="m^3")
    cfg["n0"] = t.number("n0", 0.1, gt=0, unit="cycles/m")
    cfg["waviness"] = t.number("waviness", 2.0, gt=0)
    band = t.numbers("band", [0.001, 10.0], length=2, gt=0, unit="cycles/m")
    if not band[1] > band[0]:
        raise ScenarioError(t.key("band"), f"needs band[0] < band[1], got [{band[0]:g}, {band[1]:g}]")
    cfg["band"] = band
    cfg["dn"] = t.number("dn", None, gt=0, unit="cycles/m")
    cfg["patch_length"] = t.number("patch_length", None, gt=0, unit="m")
    n_x = math.ceil(cfg["length"] / cfg["dx"] - 1e-9) + 1
    if n_x > MAX_ROAD_SAMPLES:
        raise ScenarioError(t.key("dx"), f"the road would have {n_x} samples (length/dx + 1), more than "
                                         f"{MAX_ROAD_SAMPLES}; increase road.dx or shorten road.length")
    step = cfg["dn"] if cfg["dn"] is not None else 1.0 / cfg["length"]
    n_f = math.floor((band[1] - band[0]) / step + 1e-9) + 1
    if n_f > MAX_ROAD_FREQUENCIES:
        raise ScenarioError(t.key("dn"), f"the road would sum {n_f} spectral lines ((band[1] - band[0])/dn + 1), "
                                         f"more than {MAX_ROAD_FREQUENCIES}; increase road.dn or narrow road.band")
    return cfg, None


def _resolve(file: str, base_dir) -> Path:
    path = Path(file)
    return Path(base_dir) / path if not path.is_absolute() and base_dir is not None else path


def read_profile(file: str, base_dir: Path | str | None = None, *, key: str = "file"):
    """Read a road profile file: returns ``(x (n,), elevation (n,), sha256 hex)``, both in m.

    CSV/text: two numeric columns ``x, elevation`` separated by a comma or
    whitespace, ``#`` comments and one optional header line. ``.npz``: arrays
    ``x`` and ``elevation`` (read without pickle). ``x`` must be finite and
    strictly increasing with at least 2 stations. Relative paths are taken
    from ``base_dir``. Errors are ``ScenarioError`` under ``key``.
    """
    path = _resolve(file, base_dir)
    if not path.exists():
        raise ScenarioError(key, f"no such file: {path}")
    if not path.is_file():
        raise ScenarioError(key, f"not a regular file: {path}")
    size = path.stat().st_size
    if size > MAX_PROFILE_BYTES:
        raise ScenarioError(key, f"{path}: {size} bytes, larger than the {MAX_PROFILE_BYTES} bytes allowed")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(key, f"cannot read {path}: {exc.strerror or exc}") from None
    digest = hashlib.sha256(raw).hexdigest()
    if path.suffix.lower() == ".npz":
        x, z = _profile_npz(path, key)
    else:
        x, z = _profile_text(path, raw, key)
    if x.size < 2:
        raise ScenarioError(key, f"{path}: needs at least 2 stations, got {x.size}")
    for name, a in (("x", x), ("elevation", z)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ScenarioError(key, f"{path}: {name} must be finite, got {a[bad[0]]} at station {bad[0]}")
    steps = np.flatnonzero(np.diff(x) <= 0)
    if steps.size:
        i = int(steps[0])
        raise ScenarioError(key, f"{path}: x must be strictly increasing, got {x[i]:g} then {x[i + 1]:g} at "
                                 f"stations {i} and {i + 1}")
    return x, z, digest


def _profile_npz(path: Path, key):
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [n for n in ("x", "elevation") if n not in data.files]
            if missing:
                raise ScenarioError(key, f"{path}: needs arrays 'x' and 'elevation', missing {', '.join(missing)}")
            arrays = [data[n] for n in ("x", "elevation")]
    except ScenarioError:
        raise
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ScenarioError(key, f"{path}: not a readable NPZ file without pickled objects ({exc})") from None
    for name, a in zip(("x", "elevation"), arrays):
        if a.ndim != 1 or a.dtype.kind not in "fiu":
            raise ScenarioError(key, f"{path}: '{name}' must be a 1-D numeric array, got {a.dtype} shape {a.shape}")
    if arrays[0].shape != arrays[1].shape:
        raise ScenarioError(key, f"{path}: 'x' and 'elevation' differ in length ({arrays[0].size} vs "
                                 f"{arrays[1].size})")
    return arrays[0].astype(float), arrays[1].astype(float)


def _profile_text(path: Path, raw: bytes, key):
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ScenarioError(key, f"{path}: not a UTF-8 text file (expected CSV: x, elevation in m)") from None
    xs, zs, seen_data = [], [], False
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        cells = [c.strip() for c in (body.split(",") if "," in body else body.split())]
        try:
            if len(cells) != 2:
                raise ValueError
            x, z = float(cells[0]), float(cells[1])
        except ValueError:
            if not seen_data and not xs:
                seen_data = True  # the first non-comment line may be a header
                continue
            raise ScenarioError(key, f"{path}, line {lineno}: expected 2 numbers (x m, elevation m), got "
                                     f"{_fmt(line.strip())}") from None
        seen_data = True
        xs.append(x)
        zs.append(z)
    return np.array(xs, float), np.array(zs, float)


def _outputs_config(data, L: float) -> dict:
    t = _Table({} if data is None else data, "outputs", OUTPUT_KEYS)
    pts = t.number_or_numbers("points", [0.5 * L], ge=0, le=L, unit="m")
    return {"points": pts if isinstance(pts, list) else [pts], "csv": t.boolean("csv", False)}


# --------------------------------------------------------------------------- memory
def available_memory() -> int | None:
    """Bytes of memory available now (Linux MemAvailable, else physical memory), or ``None``."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def memory_terms(n_steps: int, n_modes: int, n_dof_beam: int, n_vdof: int, n_axles: int, n_road: int) -> dict:
    """Rough peak memory (bytes) of one run, by the key that controls each term.

    The scan stores per step the modal state (3 × n_modes plus the modal
    force), the vehicle state and the tyre quantities; the stacked history is
    copied once into the result (factor 3 for the peak). The modal analysis
    holds a few dense n_dof² matrices; the ISO road sums 256 spectral lines
    at a time over all its samples.
    """
    per_step = 4 * n_modes + 4 * n_vdof + 12 * n_axles + 2
    return {
        "dt": 8 * 3 * (n_steps + 1) * per_step,
        "beam.n_elements": 8 * 8 * n_dof_beam * n_dof_beam,
        "road.dx": 8 * 3 * 256 * n_road,
    }


def _check_memory(terms: dict, n_steps: int, n_modes: int) -> int:
    total = sum(terms.values())
    avail = available_memory()
    if avail is not None and total > MEMORY_FRACTION * avail:
        key = max(terms, key=terms.get)
        gib = total / 2**30
        if key == "dt":
            msg = (f"the run needs about {gib:.3g} GiB ({n_steps} time steps x {n_modes} bridge modes), more than "
                   f"{MEMORY_FRACTION:.0%} of the {avail / 2**30:.3g} GiB available; increase dt, set a shorter "
                   "duration or fewer n_modes")
        elif key == "beam.n_elements":
            msg = f"the modal analysis needs about {gib:.3g} GiB, more than available; use fewer elements"
        else:
            msg = f"the road needs about {gib:.3g} GiB, more than available; increase road.dx"
        raise ScenarioError(key, msg)
    return total


# --------------------------------------------------------------------------- the scenario
@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: the vbijax objects of one run and its normalised configuration.

    ``config`` is the scenario with every default filled in (JSON-serialisable;
    it goes into result files). ``vehicle`` is a vehicle (with ``speed`` m/s,
    ``acceleration`` m/s², ``approach_length`` m) or a tuple of
    ``vbijax.MovingVehicle``. ``dt``, ``duration`` s; ``points`` bridge
    positions (m) to report; ``n_steps`` the number of time steps;
    ``memory_estimate`` bytes; ``inputs`` the data files read, by key
    (``{"road.file": {"path", "sha256", "n_stations"}}``). ``run``
    simulates it.
    """

    config: dict
    beam: object
    vehicle: object
    speed: float | None
    acceleration: float
    approach_length: float
    dt: float
    duration: float | None
    n_modes: int | None
    gravity: float
    road: object
    integrator: object
    contact: object
    points: tuple
    n_steps: int
    memory_estimate: int
    source: str | None = None
    inputs: dict = dataclasses.field(default_factory=dict)

    def simulate_kwargs(self) -> dict:
        """Keyword arguments of ``vbijax.simulate`` besides ``beam`` and ``vehicle``."""
        kw = dict(dt=self.dt, road=self.road, integrator=self.integrator, contact=self.contact,
                  duration=self.duration, n_modes=self.n_modes, gravity=self.gravity, bridge_points=self.points)
        if self.config["precision"] == "float32":
            kw["dtype"] = "float32"
        if self.speed is not None:
            kw.update(speed=self.speed, acceleration=self.acceleration, approach_length=self.approach_length)
        return kw

    def run(self):
        """Simulate the scenario: ``vbijax.simulate`` → ``vbijax.Result``."""
        from ._simulate import simulate

        return simulate(self.beam, self.vehicle, **self.simulate_kwargs())

    def describe(self) -> str:
        """A few lines on what will run (for ``vbijax simulate --check``)."""
        c = self.config
        b = c["beam"]
        vehicles = c["vehicle"] if isinstance(c["vehicle"], list) else [c["vehicle"]]
        lines = [
            f"beam: L = {b['length']:g} m, EI = {b['E'] * b['I']:.4g} N m^2, {b['mass_per_length']:g} kg/m, "
            f"{b['n_elements']} elements, damping ratio {b['damping_ratio']:g}, {len(b['supports'])} supports, "
            f"{len(b['damage'])} damage zones",
            f"vehicles: {', '.join(v['type'] for v in vehicles)}",
            f"road: {c['road']['type']}" + (f" class {c['road']['class']} seed {c['road']['seed']}"
                                            if c["road"]["type"] == "iso8608" else ""),
            f"time: {self.n_steps} steps of {self.dt:g} s ({self.n_steps * self.dt:g} s), "
            f"integrator {c['integrator']['type']}, contact {c['contact']['type']}",
            f"memory: about {self.memory_estimate / 2**20:.3g} MiB",
        ]
        return "\n".join(lines)


def _read_toml(path: Path) -> dict:
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError("", f"{source}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError("", f"{source}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError("", f"{source}: cannot read ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError("", f"{source}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"{source}: not valid TOML: {exc}") from None
    return data


def _load(path, parse):
    """Read the TOML file ``path`` and ``parse`` it; errors name the file."""
    path = Path(path)
    data = _read_toml(path)
    try:
        return parse(data, base_dir=path.parent, source=str(path))
    except ScenarioError as exc:
        raise ScenarioError(exc.key, exc.message, source=str(path)) from None


def load_scenario(path) -> Scenario:
    """Read and validate a TOML scenario file (see ``docs/scenario-files.md``).

    Relative file names inside it (``road.file``) are taken from the file's
    folder. Raises ``ScenarioError`` naming the file and the key path.
    """
    return _load(path, parse_scenario)


def parse_scenario(data: Mapping, *, base_dir=None, source: str | None = None) -> Scenario:
    """Validate a scenario given as a mapping (what ``tomllib.loads`` returns).

    ``base_dir`` resolves relative profile files. Raises ``ScenarioError``.
    """
    return _parse(data, base_dir, source)


def _parse(data: Mapping, base_dir, source, travel=None, check_memory=True) -> Scenario:
    """``parse_scenario``; ``travel`` (lo, hi) m overrides the stretch the road must cover
    (a sweep's longest run), ``check_memory`` off where the caller estimates memory itself."""
    if isinstance(data, Mapping) and "sweep" in data:
        raise ScenarioError("sweep", "this is a sweep file: run it with 'vbijax sweep' (vb.load_sweep_file), not as "
                                     "a single scenario")
    top = _Table(data, "", TOP_KEYS)
    for key in ("title", "description"):
        if top.has(key):
            top.string(key)
    beam_cfg = _beam_config(top._get("beam", _MISSING))
    L = beam_cfg["length"]

    raw_vehicle = top._get("vehicle", _MISSING)
    if isinstance(raw_vehicle, list):
        if not raw_vehicle:
            raise ScenarioError("vehicle", "must hold at least one vehicle, got an empty array")
        for key in ("speed", "acceleration", "approach_length"):
            if top.has(key):
                raise ScenarioError(key, "not allowed with an array of vehicles ([[vehicle]]): give each vehicle "
                                         "its own speed, start and acceleration")
        vehicle_cfg = [_vehicle_config(v, _join("vehicle", i), True) for i, v in enumerate(raw_vehicle)]
        speed = acceleration = approach = None
        events = [(_join("vehicle", i), v["start"], v["speed"], v["acceleration"], _offsets(v))
                  for i, v in enumerate(vehicle_cfg)]
    else:
        vehicle_cfg = _vehicle_config(raw_vehicle, "vehicle", False)
        speed = top.number("speed", gt=0, unit="m/s")
        acceleration = top.number("acceleration", 0.0, unit="m/s^2")
        approach = top.number("approach_length", 0.0, ge=0, unit="m")
        events = [("acceleration", -approach, speed, acceleration, _offsets(vehicle_cfg))]

    dt = top.number("dt", 1e-3, gt=0, unit="s")
    duration = top.number("duration", None, gt=0, unit="s")
    t_end = duration if duration is not None else _end_time(L, events)
    n_steps = step_count(t_end, dt)
    n_dof_beam = 2 * (beam_cfg["n_elements"] + 1)
    n_modes = top.integer("n_modes", None, ge=1, le=n_dof_beam)
    gravity = top.number("gravity", 9.81, gt=0, unit="m/s^2")
    precision = top.choice("precision", ("float64", "float32"), "float64")

    road_cfg, profile = _road_config(top._get("road", None), travel or _travel(events, n_steps * dt), base_dir)
    kind, it = _typed(top._get("integrator", {}), "integrator", INTEGRATOR_KINDS, default_type="hht")
    integ_cfg = {"type": kind}
    if kind == "hht":
        integ_cfg["alpha"] = it.number("alpha", -0.41421, ge=-0.5, le=0)
    else:
        integ_cfg["beta"] = it.number("beta", 0.25, ge=0, le=0.5)
        integ_cfg["gamma"] = it.number("gamma", 0.5, ge=0.5, le=1)
    kind, ct = _typed(top._get("contact", {}), "contact", CONTACT_KINDS, default_type="linear")
    contact_cfg = {"type": kind}
    if kind == "smooth":
        contact_cfg["smoothing_length"] = ct.number("smoothing_length", 1e-4, gt=0, unit="m")
        contact_cfg["iterations"] = ct.integer("iterations", 8, ge=1, le=100)
    outputs_cfg = _outputs_config(top._get("outputs", None), L)

    vehicles = vehicle_cfg if isinstance(vehicle_cfg, list) else [vehicle_cfg]
    n_road = 0
    if road_cfg["type"] == "iso8608":
        n_road = math.ceil(road_cfg["length"] / road_cfg["dx"] - 1e-9) + 1
    elif profile is not None:
        n_road = profile[0].size
    terms = memory_terms(n_steps, n_modes or n_dof_beam, n_dof_beam, sum(_n_dof(v) for v in vehicles),
                         sum(len(_offsets(v)) for v in vehicles), n_road)
    memory = _check_memory(terms, n_steps, n_modes or n_dof_beam) if check_memory else sum(terms.values())

    config = {
        "title": data.get("title", ""), "description": data.get("description", ""), "beam": beam_cfg,
        "vehicle": vehicle_cfg, "dt": dt, "duration": duration, "n_modes": n_modes, "gravity": gravity,
        "precision": precision,
        "road": road_cfg, "integrator": integ_cfg, "contact": contact_cfg, "outputs": outputs_cfg,
    }
    if speed is not None:
        config.update(speed=speed, acceleration=acceleration, approach_length=approach)
    # Optional keys left unset are omitted (not null), so that the config is itself a valid scenario.
    config = _drop_none(config)
    inputs = {}
    if profile is not None:
        inputs["road.file"] = {"path": str(_resolve(road_cfg["file"], base_dir)), "sha256": profile[2],
                               "n_stations": int(profile[0].size)}
    beam, vehicle, road, integrator, contact = _build(config, profile)
    n_free = int(beam.free_dofs.size)
    if n_modes is not None and n_modes > n_free:
        raise ScenarioError("n_modes", f"must be an integer in [1, {n_free}] (the beam's free DOFs), got {n_modes}")
    return Scenario(
        config=config, beam=beam, vehicle=vehicle, speed=speed, acceleration=acceleration or 0.0,
        approach_length=approach or 0.0, dt=dt, duration=duration, n_modes=n_modes, gravity=gravity, road=road,
        integrator=integrator, contact=contact, points=tuple(outputs_cfg["points"]), n_steps=n_steps,
        memory_estimate=memory, source=source, inputs=inputs,
    )


def _drop_none(value):
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


# --------------------------------------------------------------------------- build the objects
@contextlib.contextmanager
def _core(key: str):
    """A ValueError from a vbijax constructor becomes a ScenarioError under ``key``."""
    try:
        yield
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(key, str(exc)) from None


def _build_vehicle(cfg: dict, key: str):
    from . import _vehicle as vh

    params = {k: v for k, v in cfg.items() if k not in ("type",) + EVENT_KEYS}
    with _core(key):
        if cfg["type"] == "moving_force":
            vehicle = vh.MovingForce(np.asarray(params["force"], float), np.asarray(params["axle_offsets"], float))
        elif cfg["type"] == "linear":
            import jax.numpy as jnp

            vehicle = vh.LinearVehicle(
                *(jnp.asarray(params[n], dtype=float) for n in ("mass", "damping", "stiffness", "contact_matrix",
                                                                "tyre_stiffness", "tyre_damping", "axle_offsets")),
                tuple(params["dof_names"]))
        else:
            cls = {"sprung_mass": vh.SprungMass, "quarter_car": vh.QuarterCar, "half_car": vh.HalfCar}[cfg["type"]]
            vehicle = cls(**params)
        if "speed" in cfg:
            return vh.MovingVehicle(vehicle, cfg["speed"], cfg["start"], cfg["acceleration"])
    return vehicle


def _build(config: dict, profile):
    import jax

    from ._beam import Beam, Support, zone_factors
    from ._contact import LinearContact, SmoothContact
    from ._integrator import HHT, Newmark
    from ._road import Profile, iso8608

    b = config["beam"]
    supports = []
    for s in b["supports"]:
        if s["type"] == "spring":
            supports.append(Support.spring(s["position"], vertical=s["vertical"], rotational=s["rotational"]))
        else:
            supports.append((s["type"], s["position"]))
    with _core("beam"):
        beam = Beam.uniform(b["length"], b["E"], b["I"], b["mass_per_length"], b["n_elements"],
                            damping_ratio=b["damping_ratio"], supports=supports)
        factors = np.ones(b["n_elements"])
        for zone in b["damage"]:
            factors = factors * np.asarray(zone_factors(beam, zone["start"], zone["end"], zone["loss"]))
        if "stiffness_factors" in b:
            factors = factors * np.asarray(b["stiffness_factors"])
        if b["damage"] or "stiffness_factors" in b:
            beam = beam.with_stiffness_factors(factors)
    vc = config["vehicle"]
    vehicle = ([_build_vehicle(v, _join("vehicle", i)) for i, v in enumerate(vc)] if isinstance(vc, list)
               else _build_vehicle(vc, "vehicle"))

    r = config["road"]
    road = None
    with _core("road"):
        if r["type"] == "iso8608":
            road = iso8608(jax.random.PRNGKey(r["seed"]), r["class"], r["length"], start=r["start"], dx=r["dx"],
                           gd=r.get("gd"), n0=r["n0"], waviness=r["waviness"], band=tuple(r["band"]),
                           dn=r.get("dn"), patch_length=r.get("patch_length"))
        elif r["type"] == "profile":
            import jax.numpy as jnp

            road = Profile(jnp.asarray(profile[0]), jnp.asarray(profile[1]))
            if "patch_length" in r:
                road = road.moving_average(r["patch_length"])
    i = config["integrator"]
    with _core("integrator"):
        integrator = HHT(alpha=i["alpha"]) if i["type"] == "hht" else Newmark(beta=i["beta"], gamma=i["gamma"])
    c = config["contact"]
    with _core("contact"):
        contact = (SmoothContact(c["smoothing_length"], c["iterations"]) if c["type"] == "smooth"
                   else LinearContact())
    return beam, vehicle, road, integrator, contact


# --------------------------------------------------------------------------- sweep files
SWEEP_KEYS = ("locations", "severities", "zone_length", "healthy", "speeds", "road_seeds", "outputs",
              "bridge_points", "chunk_size")
MAX_SWEEP_SCENARIOS = 1_000_000


@dataclasses.dataclass(frozen=True, eq=False)
class SweepPlan:
    """A validated sweep file: a base ``Scenario`` and the grid of crossings to run.

    Scenario ``i`` has a damage zone of ``zone_length`` m centred at
    ``labels["location"][i]`` (m; ``None`` for the healthy reference) with EI
    loss ``labels["severity"][i]``, runs at ``labels["speed"][i]`` m/s on the
    road of seed ``labels["seed"][i]`` (``None``: the base road). ``factors``
    (n, n_elements), ``speeds`` (n,) m/s, ``road`` ``None`` / a Profile / a
    ``vbijax.RandomRoad``, ``road_keys`` (n, 2) uint32 or ``None``;
    ``config`` the normalised ``[sweep]`` table; ``n_steps`` steps of the
    longest crossing (every scenario runs that long); ``memory_per_scenario``
    bytes; ``bridge_f1`` Hz of the healthy beam. ``run`` calls
    ``vbijax.sweep``.
    """

    scenario: Scenario
    config: dict
    factors: np.ndarray
    speeds: np.ndarray
    road: object
    road_keys: np.ndarray | None
    outputs: tuple
    bridge_points: tuple
    chunk_size: int
    labels: dict
    n_steps: int
    memory_per_scenario: int
    bridge_f1: float
    source: str | None = None

    @property
    def n_scenarios(self) -> int:
        return int(self.factors.shape[0])

    def sweep_kwargs(self) -> dict:
        """Keyword arguments of ``vbijax.sweep`` besides beam, vehicle and stiffness factors."""
        s = self.scenario
        kw = dict(speed=self.speeds, dt=s.dt, road=self.road, outputs=self.outputs,
                  bridge_points=self.bridge_points, integrator=s.integrator, contact=s.contact, n_modes=s.n_modes,
                  approach_length=s.approach_length, gravity=s.gravity, chunk_size=self.chunk_size)
        if self.road_keys is not None:
            kw["road_keys"] = self.road_keys
        if s.config["precision"] == "float32":
            kw["dtype"] = "float32"
        return kw

    def run(self, store=None, progress: bool = True) -> dict:
        """Run the sweep (resumable in ``store``): ``vbijax.sweep``'s dict of channels."""
        from ._sweep import sweep

        return sweep(self.scenario.beam, self.scenario.vehicle, self.factors, store=store, progress=progress,
                     **self.sweep_kwargs())

    def describe(self) -> str:
        c = self.config
        return "\n".join([
            self.scenario.describe().split("\ntime:")[0],
            f"sweep: {self.n_scenarios} crossings = {len(c['locations'])} locations x {len(c['severities'])} "
            f"severities{' + healthy' if c['healthy'] else ''}, x {len(c['speeds'])} speeds, "
            f"x {len(c['road_seeds']) if c.get('road_seeds') else 1} roads; zone {c['zone_length']:g} m",
            f"time: {self.n_steps} steps of {self.scenario.dt:g} s each, chunks of {self.chunk_size}",
            f"memory: about {self.memory_per_scenario * self.chunk_size / 2**20:.3g} MiB per chunk",
        ])


def load_sweep_file(path) -> SweepPlan:
    """Read and validate a sweep file: a scenario file with a ``[sweep]`` table (see
    ``docs/scenario-files.md``). Raises ``ScenarioError`` naming the file and key path."""
    return _load(path, parse_sweep)


def _channel_width(name: str, n_vdof: int, n_axles: int, n_points: int) -> int:
    if name.startswith("vehicle_"):
        return n_vdof
    if name.startswith("contact_"):
        return n_axles
    return 1 if name.startswith("midspan_") else n_points


def parse_sweep(data: Mapping, *, base_dir=None, source: str | None = None) -> SweepPlan:
    """Validate a sweep given as a mapping; see ``load_sweep_file``."""
    from ._sweep import CHANNELS

    top = _Table(data, "", TOP_KEYS + ("sweep",))
    base = {k: v for k, v in data.items() if k != "sweep"}
    st = _Table(top._get("sweep", _MISSING), "sweep", SWEEP_KEYS)
    if isinstance(base.get("vehicle"), list):
        raise ScenarioError("vehicle", "a sweep takes one vehicle: use a [vehicle] table, not [[vehicle]]")
    for key, why in (("acceleration", "a sweep runs every crossing at constant speed"),
                     ("duration", "a sweep runs every crossing until its last axle leaves the span")):
        if key in base and not (key == "acceleration" and base[key] == 0):
            raise ScenarioError(key, f"not allowed in a sweep file: {why}")
    # Validate the base scenario first (its speed is the default sweep speed); its own memory is
    # checked below, per chunk.
    first = _parse(base, base_dir, source, check_memory=False)
    L = first.config["beam"]["length"]
    n_el = first.config["beam"]["n_elements"]

    locations = st.numbers("locations", ge=0, le=L, unit="m")
    severities = st.numbers("severities", gt=0, lt=1)
    zone = st.number("zone_length", L / 10, gt=0, le=L, unit="m")
    healthy = st.boolean("healthy", True)
    speeds = st.numbers("speeds", [first.speed], gt=0, unit="m/s")
    road_type = first.config["road"]["type"]
    seeds = None
    if st.has("road_seeds"):
        if road_type != "iso8608":
            raise ScenarioError(st.key("road_seeds"), f"needs a random road ([road] type = 'iso8608'), the road is "
                                                      f"{road_type!r}")
        raw = st.array("road_seeds", min_len=1)
        seeds = [_integer(_join(st.key("road_seeds"), i), s, ge=0, le=2**32 - 1) for i, s in enumerate(raw)]
    outputs = st.array("outputs", ["vehicle_acceleration", "midspan_acceleration"], min_len=1)
    for i, name in enumerate(outputs):
        _choice(_join(st.key("outputs"), i), name, tuple(CHANNELS))
    if len(set(outputs)) != len(outputs):
        raise ScenarioError(st.key("outputs"), f"channels repeated: {outputs!r}")
    points = st.numbers("bridge_points", [], min_len=0, ge=0, le=L, unit="m")
    if any(o.startswith("bridge_") for o in outputs) and not points:
        raise ScenarioError(st.key("bridge_points"), "give positions (m) for the bridge_* channels")
    chunk = st.integer("chunk_size", 64, ge=1, le=MAX_SWEEP_SCENARIOS)

    cases = [(loc, sev) for loc in locations for sev in severities]
    if healthy:
        cases = [(None, 0.0)] + cases
    road_list = seeds if seeds is not None else [None]
    n = len(cases) * len(speeds) * len(road_list)
    if n > MAX_SWEEP_SCENARIOS:
        raise ScenarioError("sweep", f"{n} crossings, more than {MAX_SWEEP_SCENARIOS}")

    # Every crossing runs as long as the slowest, and the fastest goes farthest in that time: the road
    # must cover that stretch. Re-validate the base with it (defaults for road.start/length follow it).
    offsets = _offsets(first.config["vehicle"])
    approach = first.approach_length
    t_end = (L + approach + max(offsets)) / min(speeds)
    n_steps = max(math.ceil(t_end / first.dt - 1e-6), 1)
    travel = (-approach - max(offsets), -approach + max(speeds) * n_steps * first.dt)
    scenario = _parse(base, base_dir, source, travel=travel, check_memory=False)

    # Memory of one crossing inside a chunk: its own modal analysis, drive arrays, road and outputs.
    n_vdof, n_axles = _n_dof(scenario.config["vehicle"]), len(offsets)
    n_dof = 2 * (n_el + 1)
    width = sum(_channel_width(o, n_vdof, n_axles, len(points)) for o in outputs)
    r = scenario.config["road"]
    n_road = math.ceil(r["length"] / r["dx"] - 1e-9) + 1 if r["type"] == "iso8608" and seeds is not None else 0
    per = 8 * ((n_steps + 1) * (3 * width + 12 * n_axles + 4 * (scenario.n_modes or n_dof)) + 8 * n_dof * n_dof
               + 3 * 256 * n_road)
    avail = available_memory()
    if avail is not None:
        limit = MEMORY_FRACTION * avail
        total_out = 8 * 2 * n * (n_steps + 1) * width  # the merged result and the store read back
        if total_out > limit:
            raise ScenarioError(st.key("outputs"), f"the sweep's outputs need about {total_out / 2**30:.3g} GiB "
                                                   f"({n} crossings x {n_steps + 1} steps x {width} values), more "
                                                   f"than {MEMORY_FRACTION:.0%} of the {avail / 2**30:.3g} GiB "
                                                   "available; request fewer channels or crossings, or a larger dt")
        if min(chunk, n) * per > limit:
            fit = int(limit // per)
            if fit < 1:
                raise ScenarioError("dt", f"one crossing needs about {per / 2**30:.3g} GiB, more than "
                                          f"{MEMORY_FRACTION:.0%} of the {avail / 2**30:.3g} GiB available; "
                                          "increase dt or use fewer n_modes")
            raise ScenarioError(st.key("chunk_size"), f"a chunk of {min(chunk, n)} crossings needs about "
                                                      f"{min(chunk, n) * per / 2**30:.3g} GiB, more than "
                                                      f"{MEMORY_FRACTION:.0%} of the {avail / 2**30:.3g} GiB "
                                                      f"available; use chunk_size = {fit} or less")

    from ._beam import zone_factors

    beam = scenario.beam
    base_f = np.asarray(beam.stiffness_factors, float)
    rows, labels = [], {"location": [], "severity": [], "speed": [], "seed": []}
    for seed in road_list:
        for speed in speeds:
            for loc, sev in cases:
                f = base_f.copy()
                if loc is not None:
                    lo, hi = max(0.0, loc - zone / 2), min(L, loc + zone / 2)
                    f = f * np.asarray(zone_factors(beam, lo, hi, sev))
                rows.append(f)
                labels["location"].append(loc)
                labels["severity"].append(sev)
                labels["speed"].append(speed)
                labels["seed"].append(seed)
    road, keys = scenario.road, None
    if seeds is not None:
        import jax

        from ._road import RandomRoad

        road = RandomRoad(r["class"], r["length"], start=r["start"], dx=r["dx"], gd=r.get("gd"), n0=r["n0"],
                          waviness=r["waviness"], band=tuple(r["band"]), dn=r.get("dn"),
                          patch_length=r.get("patch_length"))
        keys = np.stack([np.asarray(jax.random.PRNGKey(s)) for s in labels["seed"]]).astype(np.uint32)
    config = {"locations": locations, "severities": severities, "zone_length": zone, "healthy": healthy,
              "speeds": speeds, "outputs": list(outputs), "bridge_points": points, "chunk_size": chunk}
    if seeds is not None:
        config["road_seeds"] = seeds
    # The normalised base keeps its own speed; the sweep's speeds are in the [sweep] table.
    return SweepPlan(
        scenario=scenario, config=config, factors=np.stack(rows), speeds=np.asarray(labels["speed"], float),
        road=road, road_keys=keys, outputs=tuple(outputs), bridge_points=tuple(points), chunk_size=chunk,
        labels=labels, n_steps=n_steps, memory_per_scenario=per,
        bridge_f1=float(np.asarray(beam.with_stiffness_factors(np.ones(n_el)).natural_frequencies(1))[0]),
        source=source,
    )
