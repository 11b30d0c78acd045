"""The tables of a scenario file: their keys, units, bounds and defaults, read into a normalised config.

Each reader takes one TOML table (``[beam]``, ``[vehicle]``, ``[road]``,
``[integrator]``, ``[contact]``, ``[outputs]``), checks every key (pure
Python, nothing built yet) and returns it as a plain dict with every default
filled in. ``docs/scenario-files.md`` documents every key with its unit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._profile_file import read_profile
from ._schema import MISSING, ScenarioError, Table, fmt, join, matrix, number, typed, what

#: Largest beam accepted: the modal analysis is a dense eigenproblem, O(n_elements³).
MAX_ELEMENTS = 2000
#: Largest ISO 8608 road: samples along x and spectral lines (the harmonic sum costs their product).
MAX_ROAD_SAMPLES = 2_000_000
MAX_ROAD_FREQUENCIES = 100_000
#: Half-car parameters (the full car's are these per wheel, with roll inertia and track width).
_HALF_CAR = (("body_mass", True, "pos", "kg"), ("pitch_inertia", True, "pos", "kg m^2"),
             ("front_axle_mass", True, "pos", "kg"), ("rear_axle_mass", True, "pos", "kg"),
             ("front_suspension_stiffness", True, "pos", "N/m"), ("rear_suspension_stiffness", True, "pos", "N/m"),
             ("front_tyre_stiffness", True, "pos", "N/m"), ("rear_tyre_stiffness", True, "pos", "N/m"),
             ("front_distance", True, "pos", "m"), ("rear_distance", True, "pos", "m"),
             ("front_suspension_damping", False, "nonneg", "N s/m"),
             ("rear_suspension_damping", False, "nonneg", "N s/m"),
             ("front_tyre_damping", False, "nonneg", "N s/m"), ("rear_tyre_damping", False, "nonneg", "N s/m"))
#: Vehicle parameters per type: (key, required?, lower bound kind, unit). "pos": > 0, "nonneg": >= 0.
VEHICLE_PARAMETERS = {
    "moving_force": (("force", True, "pos", "N"), ("axle_offsets", False, "nonneg", "m")),
    "sprung_mass": (("mass", True, "pos", "kg"), ("stiffness", True, "pos", "N/m"),
                    ("damping", False, "nonneg", "N s/m")),
    "quarter_car": (("body_mass", True, "pos", "kg"), ("axle_mass", True, "pos", "kg"),
                    ("suspension_stiffness", True, "pos", "N/m"), ("tyre_stiffness", True, "pos", "N/m"),
                    ("suspension_damping", False, "nonneg", "N s/m"), ("tyre_damping", False, "nonneg", "N s/m")),
    "half_car": _HALF_CAR,
    # The half car's keys per wheel, and the body's roll inertia and the track width.
    "full_car": _HALF_CAR[:2] + (("roll_inertia", True, "pos", "kg m^2"),) + _HALF_CAR[2:10]
                + (("track_width", True, "pos", "m"),) + _HALF_CAR[10:],
    "linear": (("mass", True, "matrix", "kg, kg m^2"), ("damping", False, "matrix", "N s/m"),
               ("stiffness", True, "matrix", "N/m"), ("contact_matrix", True, "matrix", "-"),
               ("tyre_stiffness", True, "pos", "N/m"), ("tyre_damping", False, "nonneg", "N s/m"),
               ("axle_offsets", True, "nonneg", "m"), ("dof_names", False, "names", "-"),
               ("lateral_offsets", False, "any", "m")),
}
#: Motion keys of each entry of an array of vehicles ([[vehicle]]).
EVENT_KEYS = ("speed", "start", "acceleration")
TOP_KEYS = ("title", "description", "beam", "deck", "vehicle", "road", "speed", "acceleration", "approach_length",
            "lane_offset", "dt", "duration", "n_modes", "gravity", "precision", "integrator", "contact", "outputs")
BEAM_KEYS = ("length", "E", "I", "mass_per_length", "n_elements", "damping_ratio", "supports", "damage",
             "stiffness_factors")
DECK_KEYS = ("length", "n_girders", "girder_spacing", "n_elements", "flexural_rigidity", "torsional_rigidity",
             "mass_per_length", "torsional_inertia", "cross_flexural_rigidity", "cross_torsional_rigidity",
             "cross_mass_per_length", "cross_torsional_inertia", "cross_spacing", "damping_ratio", "supports",
             "damage")
#: Largest deck accepted: its modal analysis is a dense eigenproblem of 3 DOFs per node.
MAX_DECK_NODES = 2000
DECK_SUPPORTS = ("pinned", "fork", "fixed")
SUPPORT_KINDS = {"pinned": ("position",), "roller": ("position",), "fixed": ("position",),
                 "spring": ("position", "vertical", "rotational")}
ROAD_KINDS = {
    "smooth": (),
    "iso8608": ("class", "seed", "length", "start", "dx", "gd", "n0", "waviness", "band", "dn", "patch_length",
                "track_width"),
    "profile": ("file", "patch_length"),
}
INTEGRATOR_KINDS = {"hht": ("alpha",), "newmark": ("beta", "gamma")}
CONTACT_KINDS = {"linear": (), "smooth": ("smoothing_length", "iterations")}
OUTPUT_KEYS = ("points", "csv")


def beam_config(data) -> dict:
    """The ``[beam]`` table: geometry (m), material (Pa, m^4, kg/m), supports, damage zones."""
    t = Table(data, "beam", BEAM_KEYS)
    cfg = {
        "length": t.number("length", gt=0, unit="m"),
        "E": t.number("E", gt=0, unit="Pa"),
        "I": t.number("I", gt=0, unit="m^4"),
        "mass_per_length": t.number("mass_per_length", gt=0, unit="kg/m"),
        "n_elements": t.integer("n_elements", ge=1, le=MAX_ELEMENTS),
        "damping_ratio": t.number("damping_ratio", 0.0, ge=0, lt=1),
    }
    L, n = cfg["length"], cfg["n_elements"]
    default_supports = [{"type": "pinned", "position": 0.0}, {"type": "pinned", "position": "end"}]
    cfg["supports"] = [_support(raw, join("beam.supports", i), L, L / n)
                       for i, raw in enumerate(t.array("supports", default_supports, min_len=1))]
    cfg["damage"] = [_damage_zone(raw, join("beam.damage", i), L) for i, raw in enumerate(t.array("damage", []))]
    cfg["stiffness_factors"] = (t.numbers("stiffness_factors", length=n, gt=0, le=1)
                                if t.has("stiffness_factors") else None)
    return cfg


def deck_config(data) -> dict:
    """The ``[deck]`` table (``vbijax.Grillage.uniform``): geometry (m), girder and transverse members'
    rigidities (N m^2), masses (kg/m, kg m), supports, damage zones per girder."""
    t = Table(data, "deck", DECK_KEYS)
    cfg = {"length": t.number("length", gt=0, unit="m"),
           "n_girders": t.integer("n_girders", ge=1, le=50),
           "n_elements": t.integer("n_elements", ge=1, le=MAX_ELEMENTS)}
    n_g, n_el = cfg["n_girders"], cfg["n_elements"]
    if n_g * (n_el + 1) > MAX_DECK_NODES:
        raise ScenarioError("deck.n_elements", f"the deck would have {n_g * (n_el + 1)} nodes (n_girders x "
                                               f"(n_elements + 1)), more than {MAX_DECK_NODES}")
    cross = n_g > 1  # transverse members exist only between girders
    cfg["girder_spacing"] = t.number("girder_spacing", MISSING if cross else None, gt=0, unit="m")
    for name, unit in (("flexural_rigidity", "N m^2"), ("torsional_rigidity", "N m^2"),
                       ("mass_per_length", "kg/m"), ("torsional_inertia", "kg m")):
        cfg[name] = t.number(name, gt=0, unit=unit)
    for name, unit in (("cross_flexural_rigidity", "N m^2"), ("cross_torsional_rigidity", "N m^2")):
        cfg[name] = t.number(name, MISSING if cross else None, gt=0, unit=unit)
    for name, unit in (("cross_mass_per_length", "kg/m"), ("cross_torsional_inertia", "kg m")):
        cfg[name] = t.number(name, 0.0, ge=0, unit=unit)
    cfg["cross_spacing"] = t.number("cross_spacing", None, gt=0, unit="m")
    cfg["damping_ratio"] = t.number("damping_ratio", 0.0, ge=0, lt=1)
    cfg["supports"] = t.string("supports", "pinned")
    if cfg["supports"] not in DECK_SUPPORTS:
        raise ScenarioError(t.key("supports"), f"unknown value {cfg['supports']!r}; allowed: one of "
                                               f"{', '.join(DECK_SUPPORTS)} (under every girder at both ends)")
    cfg["damage"] = [_girder_damage_zone(raw, join("deck.damage", i), cfg["length"], n_g)
                     for i, raw in enumerate(t.array("damage", []))]
    return cfg


def _girder_damage_zone(raw, path: str, L: float, n_girders: int) -> dict:
    """One entry of ``deck.damage``: girder ``girder`` losing ``loss`` of its EI from ``start`` to ``end`` (m)."""
    zt = Table(raw, path, ("girder", "start", "end", "loss"))
    girder = zt.integer("girder", ge=0, le=n_girders - 1)
    zone = _damage_zone({k: v for k, v in raw.items() if k != "girder"}, path, L)
    return {"girder": girder, **zone}


def _support(raw, path: str, L: float, le: float) -> dict:
    """One entry of ``beam.supports`` on a beam of length ``L`` m with elements of ``le`` m."""
    kind, st = typed(raw, path, SUPPORT_KINDS)
    pos = st.raw("position", MISSING)
    if pos != "end":
        if isinstance(pos, str):
            raise ScenarioError(st.key("position"), f"must be a number (m) in [0, {L:g}] or 'end', got {fmt(pos)}")
        pos = number(st.key("position"), pos, ge=0, le=L, unit="m")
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
    return entry


def _damage_zone(raw, path: str, L: float) -> dict:
    """One entry of ``beam.damage``: ``start`` to ``end`` (m) losing ``loss`` of its EI."""
    zt = Table(raw, path, ("start", "end", "loss"))
    start = zt.number("start", ge=0, lt=L, unit="m")
    end = zt.number("end", gt=start, le=L, unit="m")
    return {"start": start, "end": end, "loss": zt.number("loss", ge=0, lt=1)}


def _linear_vehicle(t: Table) -> dict:
    """The keys of a ``linear`` vehicle: M, C, K (SI), contact matrix, tyres and axle offsets (m)."""
    mass = matrix(t.key("mass"), t.raw("mass", MISSING))
    n = len(mass)
    if len(mass[0]) != n:
        raise ScenarioError(t.key("mass"), f"must be square, got {n} x {len(mass[0])}")
    stiffness = matrix(t.key("stiffness"), t.raw("stiffness", MISSING), (n, n))
    damping = matrix(t.key("damping"), t.raw("damping", [[0.0] * n for _ in range(n)]), (n, n))
    kt = t.numbers("tyre_stiffness", gt=0, unit="N/m")
    na = len(kt)
    cmat = matrix(t.key("contact_matrix"), t.raw("contact_matrix", MISSING), (na, n))
    ct = t.numbers("tyre_damping", [0.0] * na, length=na, ge=0, unit="N s/m")
    offsets = t.numbers("axle_offsets", length=na, ge=0, unit="m")
    lateral = t.numbers("lateral_offsets", [0.0] * na, length=na, unit="m")
    names = t.array("dof_names", [f"dof{i}" for i in range(n)], min_len=n, max_len=n)
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ScenarioError(join(t.key("dof_names"), i), f"must be a non-empty string, got {what(name)}")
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
            "tyre_damping": ct, "axle_offsets": offsets, "dof_names": list(names), "lateral_offsets": lateral}


def vehicle_config(data, path: str, with_event: bool) -> dict:
    """A ``[vehicle]`` table under ``path``; ``with_event``: an entry of ``[[vehicle]]`` with its own motion."""
    extra = EVENT_KEYS if with_event else ()
    kinds = {k: tuple(p[0] for p in spec) + extra for k, spec in VEHICLE_PARAMETERS.items()}
    kind, t = typed(data, path, kinds)
    if kind == "linear":
        cfg = {"type": kind, **_linear_vehicle(t)}
    else:
        cfg = {"type": kind}
        for name, required, bound, unit in VEHICLE_PARAMETERS[kind]:
            bounds = {"gt": 0} if bound == "pos" else {"ge": 0}
            default = MISSING if required else 0.0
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


def axle_offsets(cfg) -> list[float]:
    """Axle offsets behind the first axle (m) of a vehicle config."""
    kind = cfg["type"]
    if kind == "moving_force":
        f, o = cfg["force"], cfg["axle_offsets"]
        n = max(len(f) if isinstance(f, list) else 1, len(o) if isinstance(o, list) else 1)
        return list(o) if isinstance(o, list) else [o] * n
    if kind in ("half_car", "full_car"):  # a full car's left and right wheels share their axle's offset
        return [0.0, cfg["front_distance"] + cfg["rear_distance"]]
    if kind == "linear":
        return list(cfg["axle_offsets"])
    return [0.0]


def vehicle_dofs(cfg) -> int:
    """Degrees of freedom of a vehicle config (0 for moving forces)."""
    return {"moving_force": 0, "sprung_mass": 1, "quarter_car": 2, "half_car": 4, "full_car": 7}.get(cfg["type"]) \
        if cfg["type"] != "linear" else len(cfg["mass"])


def road_type(data) -> str:
    """The type of a ``[road]`` table (``smooth`` without one), its keys checked against that type."""
    return "smooth" if data is None else typed(data, "road", ROAD_KINDS)[0]


def road_config(data, travel, base_dir: Path | None) -> tuple[dict, tuple | None]:
    """The ``[road]`` table, covering ``travel`` (lo, hi) m; with a profile file, its ``(x, z, sha256)``."""
    if data is None:
        return {"type": "smooth"}, None
    kind, t = typed(data, "road", ROAD_KINDS)
    if kind == "smooth":
        return {"type": "smooth"}, None
    if kind == "profile":
        return _profile_road(t, travel, base_dir)
    return _iso8608_road(t, travel), None


def _profile_road(t: Table, travel, base_dir) -> tuple[dict, tuple]:
    """A ``profile`` road: the file read, and checked to cover ``travel`` (lo, hi) m."""
    lo, hi = travel
    file = t.string("file")
    x, z, digest = read_profile(file, base_dir, key="road.file")
    if x[0] > lo + 1e-9 or x[-1] < hi - 1e-9:
        raise ScenarioError("road.file", f"the profile covers [{x[0]:g}, {x[-1]:g}] m but the axles travel over "
                                         f"[{lo:g}, {hi:g}] m; extend it")
    cfg = {"type": "profile", "file": file, "patch_length": t.number("patch_length", None, gt=0, unit="m")}
    return cfg, (x, z, digest)


def _iso8608_road(t: Table, travel) -> dict:
    """An ``iso8608`` road; its default start and length cover exactly ``travel`` (lo, hi) m."""
    from ._road import ISO8608_GD

    lo, hi = travel
    cls = t.string("class", "A")
    if cls.upper() not in ISO8608_GD:
        raise ScenarioError(t.key("class"), f"unknown value {cls!r}; allowed: one of A, B, C, D, E, F, G, H")
    cfg = {"type": "iso8608", "class": cls.upper(), "seed": t.integer("seed", ge=0, le=2**32 - 1)}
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
    cfg["track_width"] = t.number("track_width", None, gt=0, unit="m")
    n_x = road_samples(cfg)
    if n_x > MAX_ROAD_SAMPLES:
        raise ScenarioError(t.key("dx"), f"the road would have {n_x} samples (length/dx + 1), more than "
                                         f"{MAX_ROAD_SAMPLES}; increase road.dx or shorten road.length")
    step = cfg["dn"] if cfg["dn"] is not None else 1.0 / cfg["length"]
    n_f = math.floor((band[1] - band[0]) / step + 1e-9) + 1
    if n_f > MAX_ROAD_FREQUENCIES:
        raise ScenarioError(t.key("dn"), f"the road would sum {n_f} spectral lines ((band[1] - band[0])/dn + 1), "
                                         f"more than {MAX_ROAD_FREQUENCIES}; increase road.dn or narrow road.band")
    return cfg


def road_samples(cfg: dict) -> int:
    """Samples along x of an ``iso8608`` road config: length/dx + 1."""
    return math.ceil(cfg["length"] / cfg["dx"] - 1e-9) + 1


def integrator_config(data) -> dict:
    """The ``[integrator]`` table: HHT-α (``alpha``) or Newmark (``beta``, ``gamma``)."""
    kind, it = typed(data, "integrator", INTEGRATOR_KINDS, default_type="hht")
    cfg = {"type": kind}
    if kind == "hht":
        cfg["alpha"] = it.number("alpha", -0.41421, ge=-0.5, le=0)
    else:
        cfg["beta"] = it.number("beta", 0.25, ge=0, le=0.5)
        cfg["gamma"] = it.number("gamma", 0.5, ge=0.5, le=1)
    return cfg


def contact_config(data) -> dict:
    """The ``[contact]`` table: linear, or smoothed unilateral (``smoothing_length`` m, ``iterations``)."""
    kind, ct = typed(data, "contact", CONTACT_KINDS, default_type="linear")
    cfg = {"type": kind}
    if kind == "smooth":
        cfg["smoothing_length"] = ct.number("smoothing_length", 1e-4, gt=0, unit="m")
        cfg["iterations"] = ct.integer("iterations", 8, ge=1, le=100)
    return cfg


def deck_outputs_config(data, deck: dict) -> dict:
    """The ``[outputs]`` table on the deck of config ``deck``: (x, y) ``points`` (m) on it (default
    midspan on the centre line), ``csv``."""
    t = Table({} if data is None else data, "outputs", OUTPUT_KEYS)
    points = deck_points(t.raw("points", [[0.5 * deck["length"], 0.0]]), t.key("points"), deck)
    return {"points": points, "csv": t.boolean("csv", False)}


def deck_points(raw, path: str, deck: dict) -> list[list[float]]:
    """(x, y) points (m) under ``path``: a non-empty array of pairs on the deck of config ``deck``, x in
    [0, length], y within its outer girders."""
    L = deck["length"]
    half_width = 0.5 * (deck["n_girders"] - 1) * (deck["girder_spacing"] or 0.0)
    if not isinstance(raw, list) or not raw:
        raise ScenarioError(path, f"must be a non-empty array of [x, y] pairs (m), got {what(raw)}")
    points = []
    for i, pair in enumerate(raw):
        key = join(path, i)
        if not isinstance(pair, list) or len(pair) != 2:
            raise ScenarioError(key, f"must be an [x, y] pair (m) on a deck, got {what(pair)}")
        points.append([number(join(key, 0), pair[0], ge=0, le=L, unit="m"),
                       number(join(key, 1), pair[1], ge=-half_width, le=half_width, unit="m")])
    return points


def outputs_config(data, L: float) -> dict:
    """The ``[outputs]`` table: bridge ``points`` (m) to report (default midspan of ``L`` m), ``csv``."""
    t = Table({} if data is None else data, "outputs", OUTPUT_KEYS)
    pts = t.number_or_numbers("points", [0.5 * L], ge=0, le=L, unit="m")
    return {"points": pts if isinstance(pts, list) else [pts], "csv": t.boolean("csv", False)}
