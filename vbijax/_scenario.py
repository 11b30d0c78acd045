"""Scenario files: one simulated crossing described in TOML, validated before anything runs.

A scenario holds the beam (geometry, material, supports, damping, damage), the
vehicle(s) (a built-in type and its parameters, or M/C/K matrices), the road
(smooth, ISO 8608 class and seed, or a profile file), the motion (speed,
acceleration, approach), the time step, integrator, contact law and the bridge
positions to report. ``docs/scenario-files.md`` documents every key with its unit.

The file is read with the standard library's ``tomllib``, which parses
data and never evaluates code. Validation runs in three stages so that a
mistake costs nothing: (1) pure-Python checks of every key (type, range,
unknown keys with a did-you-mean hint; ``vbijax._scenario_tables``); (2) a
resource estimate (time steps, memory; ``vbijax._memory``) against the
memory available; (3) construction of the vbijax objects, whose own checks
(a beam that is a mechanism, an indefinite vehicle mass) are reported under
the key of the table they came from. Every failure is a ``ScenarioError``
(a ``ValueError``) whose message starts with the key path, e.g.
``vehicle.front_tyre_stiffness: must be > 0, got -3``. A sweep file
(``vbijax._sweep_plan``) is a scenario file with a ``[sweep]`` table.
"""

from __future__ import annotations

import contextlib
import dataclasses
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._memory import check_run_memory, memory_terms
from ._profile_file import resolve
from ._scenario_tables import (
    EVENT_KEYS,
    TOP_KEYS,
    axle_offsets,
    beam_config,
    contact_config,
    deck_config,
    deck_outputs_config,
    integrator_config,
    outputs_config,
    road_config,
    road_samples,
    vehicle_config,
    vehicle_dofs,
)
from ._saveat import SaveAt
from ._schema import MISSING, ScenarioError, Table, join, what
from ._vehicle import axle_travel, exit_time, step_count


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
    n_modes: int | str | None
    gravity: float
    road: object
    integrator: object
    contact: object
    points: tuple
    n_steps: int
    memory_estimate: int
    source: str | None = None
    inputs: dict = dataclasses.field(default_factory=dict)
    lane_offset: float | None = None

    def simulate_kwargs(self) -> dict:
        """Keyword arguments of ``vbijax.simulate`` besides ``beam`` and ``vehicle``."""
        kw = dict(dt=self.dt, road=self.road, integrator=self.integrator, contact=self.contact,
                  duration=self.duration, n_modes=self.n_modes, gravity=self.gravity,
                  saveat=SaveAt(bridge_points=self.points))
        if self.config["precision"] == "float32":
            kw["dtype"] = "float32"
        if self.speed is not None:
            kw.update(speed=self.speed, acceleration=self.acceleration, approach_length=self.approach_length)
        if self.lane_offset is not None:
            kw["lane_offset"] = self.lane_offset
        return kw

    def run(self):
        """Simulate the scenario: ``vbijax.simulate`` → ``vbijax.Result``."""
        from ._simulate import simulate

        return simulate(self.beam, self.vehicle, **self.simulate_kwargs())

    def describe(self) -> str:
        """A few lines on what will run (for ``vbijax simulate --check``)."""
        c = self.config
        vehicles = c["vehicle"] if isinstance(c["vehicle"], list) else [c["vehicle"]]
        if "deck" in c:
            d = c["deck"]
            bridge = (f"deck: L = {d['length']:g} m, {d['n_girders']} girders of EI = {d['flexural_rigidity']:.4g} "
                      f"N m^2, {d['n_elements']} elements each, damping ratio {d['damping_ratio']:g}, "
                      f"{d['supports']} supports, {len(d['damage'])} damage zones; lane offset "
                      f"{c['lane_offset']:g} m")
        else:
            b = c["beam"]
            bridge = (f"beam: L = {b['length']:g} m, EI = {b['E'] * b['I']:.4g} N m^2, {b['mass_per_length']:g} kg/m, "
                      f"{b['n_elements']} elements, damping ratio {b['damping_ratio']:g}, {len(b['supports'])} "
                      f"supports, {len(b['damage'])} damage zones")
        lines = [
            bridge,
            f"vehicles: {', '.join(v['type'] for v in vehicles)}",
            f"road: {c['road']['type']}" + (f" class {c['road']['class']} seed {c['road']['seed']}"
                                            if c["road"]["type"] == "iso8608" else ""),
            f"time: {self.n_steps} steps of {self.dt:g} s ({self.n_steps * self.dt:g} s), "
            f"integrator {c['integrator']['type']}, contact {c['contact']['type']}",
            f"memory: about {self.memory_estimate / 2**20:.3g} MiB",
        ]
        return "\n".join(lines)


def read_toml(path: Path) -> dict:
    """The TOML file ``path`` as a dict; a file that cannot be read or parsed is a ``ScenarioError``."""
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


def load_file(path, parse):
    """Read the TOML file ``path`` and ``parse`` it; errors name the file."""
    path = Path(path)
    data = read_toml(path)
    try:
        return parse(data, base_dir=path.parent, source=str(path))
    except ScenarioError as exc:
        raise ScenarioError(exc.key, exc.message, source=str(path)) from None


def load_scenario(path) -> Scenario:
    """Read and validate a TOML scenario file (see ``docs/scenario-files.md``).

    Relative file names inside it (``road.file``) are taken from the file's
    folder. Raises ``ScenarioError`` naming the file and the key path.
    """
    return load_file(path, parse_scenario)


def parse_scenario(data: Mapping, *, base_dir=None, source: str | None = None) -> Scenario:
    """Validate a scenario given as a mapping (what ``tomllib.loads`` returns).

    ``base_dir`` resolves relative profile files. Raises ``ScenarioError``.
    """
    if isinstance(data, Mapping) and "sweep" in data:
        raise ScenarioError("sweep", "this is a sweep file: run it with 'vbijax sweep' (vb.load_sweep_plan), not as "
                                     "a single scenario")
    crossing = read_crossing(data)
    return finish_scenario(data, crossing, _travel(crossing.events, crossing.n_steps * crossing.dt), base_dir, source)


@dataclasses.dataclass(frozen=True, eq=False)
class Crossing:
    """What a scenario's top-level keys, ``[beam]`` and ``[vehicle]`` fix, checked before the road is read.

    ``beam`` and ``vehicle`` are normalised tables (``vehicle`` a list for
    ``[[vehicle]]``); ``speed`` m/s, ``acceleration`` m/s², ``approach`` m
    (``None`` with an array of vehicles, which carry their own); ``events``
    one ``(key, start m, speed m/s, acceleration m/s², axle offsets m)`` per
    vehicle; ``dt``, ``duration`` s; ``n_steps`` time steps until the last
    axle leaves the span (or the duration ends).
    """

    top: Table
    beam: dict
    vehicle: dict | list
    speed: float | None
    acceleration: float | None
    approach: float | None
    events: list
    dt: float
    duration: float | None
    n_steps: int
    n_modes: int | str | None
    gravity: float
    precision: str
    bridge: str = "beam"
    lane_offset: float | None = None

    @property
    def n_dof(self) -> int:
        """The bridge model's DOFs: 2 per beam node, 3 per deck node (w and its two slopes)."""
        b = self.beam
        return 2 * (b["n_elements"] + 1) if self.bridge == "beam" else 3 * b["n_girders"] * (b["n_elements"] + 1)


def _bridge(top: Table) -> tuple[str, dict, float | None]:
    """``("beam" or "deck", its config, lane offset m)``: exactly one of ``[beam]`` and ``[deck]``."""
    if top.has("beam") == top.has("deck"):
        raise ScenarioError("beam" if not top.has("beam") else "deck",
                            "give exactly one bridge: a [beam] table or a [deck] table")
    if top.has("beam"):
        if top.has("lane_offset"):
            raise ScenarioError("lane_offset", "a beam has no width: a lane offset needs a [deck]")
        return "beam", beam_config(top.raw("beam", MISSING)), None
    return "deck", deck_config(top.raw("deck", MISSING)), top.number("lane_offset", 0.0, unit="m")


def read_crossing(data: Mapping) -> Crossing:
    """Check the keys of ``data`` that fix the crossing: title, beam, vehicles and motion, time steps."""
    top = Table(data, "", TOP_KEYS)
    for key in ("title", "description"):
        if top.has(key):
            top.string(key)
    bridge, beam_cfg, lane_offset = _bridge(top)
    vehicle_cfg, speed, acceleration, approach, events = _vehicles(top)
    dt = top.number("dt", 1e-3, gt=0, unit="s")
    duration = top.number("duration", None, gt=0, unit="s")
    t_end = duration if duration is not None else _end_time(beam_cfg["length"], events)
    crossing = Crossing(
        top=top, beam=beam_cfg, vehicle=vehicle_cfg, speed=speed, acceleration=acceleration, approach=approach,
        events=events, dt=dt, duration=duration, n_steps=step_count(t_end, dt), n_modes=None,
        gravity=top.number("gravity", 9.81, gt=0, unit="m/s^2"),
        precision=top.choice("precision", ("float64", "float32"), "float64"), bridge=bridge,
        lane_offset=lane_offset,
    )
    return dataclasses.replace(crossing, n_modes=_n_modes(top, crossing.n_dof))


def _n_modes(top: Table, n_dof_beam: int) -> int | str | None:
    """``n_modes``: an integer in [1, n_dof], ``"auto"`` (the default, as in ``vbijax.simulate``) or
    ``"all"`` (returned as ``None``, simulate's spelling)."""
    value = top.raw("n_modes", "auto")
    if value in ("auto", "all"):
        return None if value == "all" else value
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= n_dof_beam:
        raise ScenarioError(top.key("n_modes"), f"must be an integer in [1, {n_dof_beam}], 'auto' or 'all'; "
                                                f"got {what(value)}")
    return value


def _vehicles(top: Table) -> tuple:
    """``(vehicle config(s), speed, acceleration, approach, events)`` of ``[vehicle]`` or ``[[vehicle]]``.

    One vehicle moves by the top-level ``speed`` m/s, ``acceleration`` m/s²
    and ``approach_length`` m; each of an array of vehicles by its own (the
    three are then ``None``). ``events`` as in ``Crossing``.
    """
    raw_vehicle = top.raw("vehicle", MISSING)
    if isinstance(raw_vehicle, list):
        if not raw_vehicle:
            raise ScenarioError("vehicle", "must hold at least one vehicle, got an empty array")
        for key in ("speed", "acceleration", "approach_length"):
            if top.has(key):
                raise ScenarioError(key, "not allowed with an array of vehicles ([[vehicle]]): give each vehicle "
                                         "its own speed, start and acceleration")
        vehicle_cfg = [vehicle_config(v, join("vehicle", i), True) for i, v in enumerate(raw_vehicle)]
        events = [(join("vehicle", i), v["start"], v["speed"], v["acceleration"], axle_offsets(v))
                  for i, v in enumerate(vehicle_cfg)]
        return vehicle_cfg, None, None, None, events
    vehicle_cfg = vehicle_config(raw_vehicle, "vehicle", False)
    speed = top.number("speed", gt=0, unit="m/s")
    acceleration = top.number("acceleration", 0.0, unit="m/s^2")
    approach = top.number("approach_length", 0.0, ge=0, unit="m")
    events = [("acceleration", -approach, speed, acceleration, axle_offsets(vehicle_cfg))]
    return vehicle_cfg, speed, acceleration, approach, events


def finish_scenario(data: Mapping, crossing: Crossing, travel, base_dir, source, check_memory=True) -> Scenario:
    """The ``Scenario`` of ``crossing``: the other tables of ``data`` read, its memory estimated, its objects built.

    The road must cover ``travel`` (lo, hi) m; ``check_memory`` off where the
    caller checks the memory itself (a sweep, per chunk).
    """
    c = crossing
    road_cfg, profile = road_config(c.top.raw("road", None), travel, base_dir)
    if road_cfg.get("track_width") is not None and c.bridge == "beam":
        raise ScenarioError("road.track_width", "a two-track road needs a [deck]: a beam has one wheel line")
    integ_cfg = integrator_config(c.top.raw("integrator", {}))
    contact_cfg = contact_config(c.top.raw("contact", {}))
    if c.bridge == "deck":
        outputs_cfg = deck_outputs_config(c.top.raw("outputs", None), c.beam)
    else:
        outputs_cfg = outputs_config(c.top.raw("outputs", None), c.beam["length"])
    memory = _run_memory(c, road_cfg, profile, check_memory)
    config = {
        "title": data.get("title", ""), "description": data.get("description", ""), c.bridge: c.beam,
        "lane_offset": c.lane_offset, "vehicle": c.vehicle, "dt": c.dt, "duration": c.duration,
        "n_modes": "all" if c.n_modes is None else c.n_modes, "gravity": c.gravity,
        "precision": c.precision,
        "road": road_cfg, "integrator": integ_cfg, "contact": contact_cfg, "outputs": outputs_cfg,
    }
    if c.speed is not None:
        config.update(speed=c.speed, acceleration=c.acceleration, approach_length=c.approach)
    # Optional keys left unset are omitted (not null), so that the config is itself a valid scenario.
    config = _drop_none(config)
    inputs = {}
    if profile is not None:
        inputs["road.file"] = {"path": str(resolve(road_cfg["file"], base_dir)), "sha256": profile[2],
                               "n_stations": int(profile[0].size)}
    beam, vehicle, road, integrator, contact = _build(config, profile)
    if c.bridge == "deck":
        _check_on_deck(beam, vehicle, c.lane_offset)
    n_free = int(beam.free_dofs.size)
    if isinstance(c.n_modes, int) and c.n_modes > n_free:
        raise ScenarioError("n_modes", f"must be an integer in [1, {n_free}] (the {c.bridge}'s free DOFs), got "
                                       f"{c.n_modes}")
    return Scenario(
        config=config, beam=beam, vehicle=vehicle, speed=c.speed, acceleration=c.acceleration or 0.0,
        approach_length=c.approach or 0.0, dt=c.dt, duration=c.duration, n_modes=c.n_modes, gravity=c.gravity,
        road=road, integrator=integrator, contact=contact, n_steps=c.n_steps,
        points=tuple(tuple(p) if isinstance(p, list) else p for p in outputs_cfg["points"]),
        memory_estimate=memory, source=source, inputs=inputs, lane_offset=c.lane_offset,
    )


def _check_on_deck(deck, vehicle, lane_offset: float) -> None:
    """Every wheel on the deck's width, checked before the run (as ``simulate`` does)."""
    from ._deck_model import check_wheel_lines
    from ._vehicle import MovingVehicle

    vehicles = vehicle if isinstance(vehicle, list) else [vehicle]
    for v in vehicles:
        v = v.vehicle if isinstance(v, MovingVehicle) else v
        if hasattr(v, "lateral"):  # a moving force rides the centre line
            try:
                check_wheel_lines(deck, v.lateral(), lane_offset)
            except ValueError as exc:  # its message names lane_offset already
                raise ScenarioError("lane_offset", str(exc).removeprefix("lane_offset: ")) from None


def _run_memory(crossing: Crossing, road_cfg: dict, profile, check: bool) -> int:
    """Bytes of the run (``memory_terms``), refused above the memory allowed when ``check``."""
    c = crossing
    vehicles = c.vehicle if isinstance(c.vehicle, list) else [c.vehicle]
    n_dof_beam = c.n_dof
    n_road = 0
    if road_cfg["type"] == "iso8608":
        n_road = road_samples(road_cfg)
    elif profile is not None:
        n_road = profile[0].size
    n_modes = c.n_modes if isinstance(c.n_modes, int) else n_dof_beam  # "auto" keeps at most all of them
    terms = memory_terms(c.n_steps, n_modes, n_dof_beam, sum(vehicle_dofs(v) for v in vehicles),
                         sum(len(axle_offsets(v)) for v in vehicles), n_road)
    return check_run_memory(terms, c.n_steps, n_modes) if check else sum(terms.values())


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


def _drop_none(value):
    """``value`` with the ``None`` entries of its dicts left out, at every depth."""
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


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
    """The vehicle of a vehicle config (a ``MovingVehicle`` for an entry of ``[[vehicle]]``)."""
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
                tuple(params["dof_names"]), jnp.asarray(params["lateral_offsets"], dtype=float))
        else:
            cls = {"sprung_mass": vh.SprungMass, "quarter_car": vh.QuarterCar, "half_car": vh.HalfCar,
                   "full_car": vh.FullCar}[cfg["type"]]
            vehicle = cls(**params)
        if "speed" in cfg:
            return vh.MovingVehicle(vehicle, cfg["speed"], cfg["start"], cfg["acceleration"])
    return vehicle


def _build(config: dict, profile):
    """The vbijax objects of a normalised config: ``(beam, vehicle, road, integrator, contact)``."""
    from ._contact import LinearContact, SmoothContact
    from ._integrator import HHT, Newmark

    beam = _build_deck(config["deck"]) if "deck" in config else _build_beam(config["beam"])
    vc = config["vehicle"]
    vehicle = ([_build_vehicle(v, join("vehicle", i)) for i, v in enumerate(vc)] if isinstance(vc, list)
               else _build_vehicle(vc, "vehicle"))
    road = _build_road(config["road"], profile)
    i = config["integrator"]
    with _core("integrator"):
        integrator = HHT(alpha=i["alpha"]) if i["type"] == "hht" else Newmark(beta=i["beta"], gamma=i["gamma"])
    c = config["contact"]
    with _core("contact"):
        contact = (SmoothContact(c["smoothing_length"], c["iterations"]) if c["type"] == "smooth"
                   else LinearContact())
    return beam, vehicle, road, integrator, contact


def _build_beam(b: dict):
    """The ``Beam`` of a normalised ``[beam]`` table, its damage zones and stiffness factors applied."""
    from ._beam import Beam, Support, zone_factors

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
    return beam


def _build_deck(d: dict):
    """The ``Grillage`` of a normalised ``[deck]`` table, its girders' damage zones applied."""
    from ._grillage import Grillage

    with _core("deck"):
        deck = Grillage.uniform(d["length"], d["n_girders"], d.get("girder_spacing") or 0.0, d["n_elements"],
                                d["flexural_rigidity"], d["torsional_rigidity"], d["mass_per_length"],
                                d["torsional_inertia"], d.get("cross_flexural_rigidity") or 0.0,
                                d.get("cross_torsional_rigidity") or 0.0, d["cross_mass_per_length"],
                                d["cross_torsional_inertia"], d.get("cross_spacing"), d["damping_ratio"],
                                supports=d["supports"])
        if d["damage"]:
            factors = np.ones(deck.n_members)
            for zone in d["damage"]:
                factors = factors * np.asarray(deck.zone_factors(zone["girder"], zone["start"], zone["end"],
                                                                 zone["loss"]))
            deck = deck.with_stiffness_factors(factors)
    return deck


def _build_road(r: dict, profile):
    """The road of a normalised ``[road]`` table (``None`` for a smooth one); ``profile`` its file's (x, z, _)."""
    with _core("road"):
        if r["type"] == "iso8608":
            import jax

            from ._road import iso8608
            from ._two_track import iso8608_tracks

            kw = dict(start=r["start"], dx=r["dx"], gd=r.get("gd"), n0=r["n0"], waviness=r["waviness"],
                      band=tuple(r["band"]), dn=r.get("dn"), patch_length=r.get("patch_length"))
            key = jax.random.PRNGKey(r["seed"])
            if r.get("track_width") is not None:  # left and right tracks, the isotropic coherence between them
                return iso8608_tracks(key, r["class"], r["length"], track_width=r["track_width"], **kw)
            return iso8608(key, r["class"], r["length"], **kw)
        if r["type"] == "profile":
            import jax.numpy as jnp

            from ._road import Profile

            road = Profile(jnp.asarray(profile[0]), jnp.asarray(profile[1]))
            return road.moving_average(r["patch_length"]) if "patch_length" in r else road
    return None
