"""Sweep files: a scenario file with a ``[sweep]`` table, validated into a ``SweepPlan``.

The ``[sweep]`` table spans damage locations × severities × speeds × road
seeds around a base scenario (one ``[vehicle]``, constant speed).
``load_sweep_plan`` validates it into a ``SweepPlan`` for ``vbijax.sweep``:
the base scenario is read once, with a road that covers the fastest
crossing for as long as the slowest runs, and the memory of a chunk is
checked, suggesting a chunk size that fits. ``docs/scenario-files.md``
documents the keys.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
from jaxtyping import Float, UInt32

from ._memory import check_sweep_memory, memory_terms
from ._saveat import SaveAt
from ._scenario import Crossing, Scenario, finish_scenario, load_file, read_crossing
from ._scenario_tables import TOP_KEYS, axle_offsets, road_samples, road_type, vehicle_dofs
from ._schema import MISSING, ScenarioError, Table, choice, integer, join
from ._vehicle import step_count

SWEEP_KEYS = ("locations", "severities", "zone_length", "healthy", "speeds", "road_seeds", "outputs",
              "bridge_points", "chunk_size", "girders")
MAX_SWEEP_SCENARIOS = 1_000_000


@dataclasses.dataclass(frozen=True, eq=False)
class SweepPlan:
    """A validated sweep file: a base ``Scenario`` and the grid of crossings to run.

    Scenario ``i`` has a damage zone of ``zone_length`` m centred at
    ``labels["location"][i]`` (m; ``None`` for the healthy reference) with EI
    loss ``labels["severity"][i]``, runs at ``labels["speed"][i]`` m/s on the
    road of seed ``labels["seed"][i]`` (``None``: the base road); on a deck
    the zone is in girder ``labels["girder"][i]``. ``factors``
    (n, n_elements), ``speeds`` (n,) m/s, ``road`` ``None`` / a Profile / a
    ``vbijax.RandomRoad``, ``road_keys`` (n, 2) uint32 or ``None``;
    ``config`` the normalised ``[sweep]`` table; ``n_steps`` steps of the
    longest crossing (every scenario runs that long); ``memory_per_scenario``
    bytes; ``bridge_f1`` Hz of the healthy beam. ``run`` calls
    ``vbijax.sweep``.
    """

    scenario: Scenario
    config: dict
    factors: Float[np.ndarray, "n_scenarios n_elements"]
    speeds: Float[np.ndarray, " n_scenarios"]
    road: object
    road_keys: UInt32[np.ndarray, "n_scenarios 2"] | None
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
        """Crossings in the sweep."""
        return int(self.factors.shape[0])

    def sweep_kwargs(self) -> dict:
        """Keyword arguments of ``vbijax.sweep`` besides beam, vehicle and stiffness factors."""
        s = self.scenario
        kw = dict(speed=self.speeds, dt=s.dt, road=self.road,
                  saveat=SaveAt(channels=self.outputs, bridge_points=self.bridge_points), integrator=s.integrator,
                  contact=s.contact, n_modes=s.n_modes,
                  approach_length=s.approach_length, gravity=s.gravity, chunk_size=self.chunk_size)
        if self.road_keys is not None:
            kw["road_keys"] = self.road_keys
        if s.lane_offset is not None:
            kw["lane_offset"] = s.lane_offset
        if s.config["precision"] == "float32":
            kw["dtype"] = "float32"
        return kw

    def run(self, store=None, progress: bool = True, attrs: dict | None = None, workers="auto"):
        """Run the sweep (resumable in ``store``, with ``attrs`` stored beside, on ``workers`` as in
        ``vbijax.sweep``): ``vbijax.sweep``'s Dataset."""
        from ._sweep import sweep

        return sweep(self.scenario.beam, self.scenario.vehicle, self.factors, store=store, progress=progress,
                     attrs=attrs, workers=workers, **self.sweep_kwargs())

    def describe(self) -> str:
        """A few lines on what will run (for ``vbijax sweep --check``)."""
        c = self.config
        return "\n".join([
            self.scenario.describe().split("\ntime:")[0],
            f"sweep: {self.n_scenarios} crossings = {len(c['locations'])} locations x {len(c['severities'])} "
            f"severities{_girders_text(c)}{' + healthy' if c['healthy'] else ''}, x {len(c['speeds'])} speeds, "
            f"x {len(c['road_seeds']) if c.get('road_seeds') else 1} roads; zone {c['zone_length']:g} m",
            f"time: {self.n_steps} steps of {self.scenario.dt:g} s each, chunks of {self.chunk_size}",
            f"memory: about {self.memory_per_scenario * self.chunk_size / 2**20:.3g} MiB per chunk",
        ])


def _girders_text(config: dict) -> str:
    return f" x {len(config['girders'])} girders" if "girders" in config else ""


def load_sweep_plan(path) -> SweepPlan:
    """Read and validate a sweep file: a scenario file with a ``[sweep]`` table (see
    ``docs/scenario-files.md``). Raises ``ScenarioError`` naming the file and key path."""
    return load_file(path, parse_sweep)


def parse_sweep(data: Mapping, *, base_dir=None, source: str | None = None) -> SweepPlan:
    """Validate a sweep given as a mapping; see ``load_sweep_plan``."""
    base, st = _sweep_tables(data)
    # The base scenario's crossing first: its speed is the default sweep speed.
    crossing = read_crossing(base)
    config = _sweep_config(st, crossing, base.get("road"))
    n_steps, travel = _run_length(crossing, config["speeds"])
    # The base scenario's own memory is not checked: a sweep's is, per chunk.
    scenario = finish_scenario(base, crossing, travel, base_dir, source, check_memory=False)
    per, width = _crossing_memory(scenario, config, n_steps)
    check_sweep_memory(per, _n_crossings(config), config["chunk_size"], n_steps, width)
    factors, labels = _grid(scenario.beam, crossing.beam["length"], config)
    road, keys = _sweep_road(scenario, config.get("road_seeds"), labels["seed"])
    healthy = scenario.beam.with_stiffness_factors(np.ones(factors.shape[1]))
    # The normalised base keeps its own speed; the sweep's speeds are in the [sweep] table.
    return SweepPlan(
        scenario=scenario, config=config, factors=factors, speeds=np.asarray(labels["speed"], float),
        road=road, road_keys=keys, outputs=tuple(config["outputs"]), bridge_points=tuple(config["bridge_points"]),
        chunk_size=config["chunk_size"], labels=labels, n_steps=n_steps, memory_per_scenario=per,
        bridge_f1=float(np.asarray(healthy.natural_frequencies(1))[0]),
        source=source,
    )


def _sweep_tables(data: Mapping) -> tuple[dict, Table]:
    """The base scenario (``data`` without ``[sweep]``) and the ``[sweep]`` table, refusing what a sweep cannot run."""
    top = Table(data, "", TOP_KEYS + ("sweep",))
    base = {k: v for k, v in data.items() if k != "sweep"}
    st = Table(top.raw("sweep", MISSING), "sweep", SWEEP_KEYS)
    if isinstance(base.get("vehicle"), list):
        raise ScenarioError("vehicle", "a sweep takes one vehicle: use a [vehicle] table, not [[vehicle]]")
    for key, why in (("acceleration", "a sweep runs every crossing at constant speed"),
                     ("duration", "a sweep runs every crossing until its last axle leaves the span")):
        if key in base and not (key == "acceleration" and base[key] == 0):
            raise ScenarioError(key, f"not allowed in a sweep file: {why}")
    return base, st


def _sweep_config(st: Table, crossing: Crossing, road) -> dict:
    """The ``[sweep]`` table normalised: ``locations`` and ``zone_length`` m, ``severities`` (EI loss),
    ``healthy``, ``speeds`` m/s, ``outputs``, ``bridge_points`` m, ``chunk_size`` and any ``road_seeds``.

    ``road`` is the base scenario's ``[road]`` table (road seeds need a
    random one).
    """
    L = crossing.beam["length"]
    config = {
        "locations": st.numbers("locations", ge=0, le=L, unit="m"),
        "severities": st.numbers("severities", gt=0, lt=1),
        "zone_length": st.number("zone_length", L / 10, gt=0, le=L, unit="m"),
        "healthy": st.boolean("healthy", True),
        "speeds": st.numbers("speeds", [crossing.speed], gt=0, unit="m/s"),
    }
    if crossing.bridge == "deck":
        config["girders"] = _girders(st, crossing.beam["n_girders"])
    elif st.has("girders"):
        raise ScenarioError(st.key("girders"), "a beam has no girders: damage zones by girder need a [deck]")
    seeds = _road_seeds(st, road) if st.has("road_seeds") else None
    outputs, points = _deck_outputs(st, crossing.beam) if crossing.bridge == "deck" else _outputs(st, L)
    config.update(outputs=list(outputs), bridge_points=points,
                  chunk_size=st.integer("chunk_size", 64, ge=1, le=MAX_SWEEP_SCENARIOS))
    if seeds is not None:
        config["road_seeds"] = seeds
    n = _n_crossings(config)
    if n > MAX_SWEEP_SCENARIOS:
        raise ScenarioError("sweep", f"{n} crossings, more than {MAX_SWEEP_SCENARIOS}")
    return config


def _road_seeds(st: Table, road) -> list[int]:
    """``sweep.road_seeds``: one random road per seed, of the base's ``[road]`` (which must be ISO 8608)."""
    kind = road_type(road)
    if kind != "iso8608":
        raise ScenarioError(st.key("road_seeds"), f"needs a random road ([road] type = 'iso8608'), the road is "
                                                  f"{kind!r}")
    raw = st.array("road_seeds", min_len=1)
    return [integer(join(st.key("road_seeds"), i), s, ge=0, le=2**32 - 1) for i, s in enumerate(raw)]


def _channels(st: Table, default: list, on_deck: bool) -> list:
    """``sweep.outputs``: distinct channel names of ``vbijax.CHANNELS`` (no ``midspan_*`` on a deck)."""
    from ._saveat import CHANNELS

    outputs = st.array("outputs", default, min_len=1)
    for i, name in enumerate(outputs):
        choice(join(st.key("outputs"), i), name, tuple(CHANNELS))
        if on_deck and name.startswith("midspan_"):
            raise ScenarioError(join(st.key("outputs"), i), f"{name} is a beam's channel; on a deck use the "
                                                            "bridge_* channels at (x, y) bridge_points")
    if len(set(outputs)) != len(outputs):
        raise ScenarioError(st.key("outputs"), f"channels repeated: {outputs!r}")
    return outputs


def _outputs(st: Table, L: float) -> tuple[list, list]:
    """``sweep.outputs`` (channel names of ``vbijax.CHANNELS``) and ``sweep.bridge_points`` (m in [0, L])."""
    outputs = _channels(st, ["vehicle_acceleration", "midspan_acceleration"], on_deck=False)
    points = st.numbers("bridge_points", [], min_len=0, ge=0, le=L, unit="m")
    if any(o.startswith("bridge_") for o in outputs) and not points:
        raise ScenarioError(st.key("bridge_points"), "give positions (m) for the bridge_* channels")
    return outputs, points


def _girders(st: Table, n_girders: int) -> list[int]:
    """``sweep.girders`` on a deck: the girders (0 … n_girders − 1) whose zones are swept, default all."""
    raw = st.array("girders", list(range(n_girders)), min_len=1)
    girders = [integer(join(st.key("girders"), i), g, ge=0, le=n_girders - 1) for i, g in enumerate(raw)]
    if len(set(girders)) != len(girders):
        raise ScenarioError(st.key("girders"), f"girders repeated: {girders!r}")
    return girders


def _deck_outputs(st: Table, deck: dict) -> tuple[list, list]:
    """``sweep.outputs`` and the (x, y) ``sweep.bridge_points`` (m) on a deck, which has no midspan channels."""
    from ._scenario_tables import deck_points

    outputs = _channels(st, ["vehicle_acceleration", "bridge_acceleration"], on_deck=True)
    points = deck_points(st.raw("bridge_points", [[0.5 * deck["length"], 0.0]]), st.key("bridge_points"), deck)
    return outputs, points


def _cases(config: dict) -> list[tuple]:
    """The damage cases of a sweep config: (girder, or ``None`` on a beam; location m, or ``None`` for
    the healthy bridge; EI loss)."""
    girders = config.get("girders", [None])
    cases = [(g, loc, sev) for g in girders for loc in config["locations"] for sev in config["severities"]]
    return [(None, None, 0.0)] + cases if config["healthy"] else cases


def _n_crossings(config: dict) -> int:
    """Crossings of a sweep config: damage cases × speeds × roads."""
    return len(_cases(config)) * len(config["speeds"]) * len(config.get("road_seeds", [None]))


def _run_length(crossing: Crossing, speeds) -> tuple[int, tuple[float, float]]:
    """Time steps of every crossing, and the stretch (lo, hi) m that the road must cover.

    Every crossing runs as long as the slowest (of ``speeds`` m/s), and the
    fastest goes farthest in that time.
    """
    offsets = axle_offsets(crossing.vehicle)
    approach, dt = crossing.approach, crossing.dt
    t_end = (crossing.beam["length"] + approach + max(offsets)) / min(speeds)
    n_steps = step_count(t_end, dt)
    return n_steps, (-approach - max(offsets), -approach + max(speeds) * n_steps * dt)


def _crossing_memory(scenario: Scenario, config: dict, n_steps: int) -> tuple[int, int]:
    """Bytes of one crossing in a chunk (``memory_terms``), and the output values it keeps per step.

    A crossing holds its own modal analysis, drive arrays and outputs; its
    own road only with road seeds (else the chunk shares the base road).
    """
    vehicle, r = scenario.config["vehicle"], scenario.config["road"]
    n_vdof, n_axles = vehicle_dofs(vehicle), len(axle_offsets(vehicle))
    n_dof = int(scenario.beam.n_dof)
    width = sum(_channel_width(o, n_vdof, n_axles, len(config["bridge_points"])) for o in config["outputs"])
    n_road = road_samples(r) if r["type"] == "iso8608" and "road_seeds" in config else 0
    n_modes = scenario.n_modes if isinstance(scenario.n_modes, int) else n_dof  # "auto": at most all
    terms = memory_terms(n_steps, n_modes, n_dof, n_vdof, n_axles, n_road, kept=width)
    return sum(terms.values()), width


def _channel_width(name: str, n_vdof: int, n_axles: int, n_points: int) -> int:
    """Values per step of output channel ``name`` (``vbijax.CHANNELS``)."""
    if name.startswith("vehicle_"):
        return n_vdof
    if name.startswith("contact_"):
        return n_axles
    return 1 if name.startswith("midspan_") else n_points




def _grid(beam, L: float, config: dict) -> tuple[np.ndarray, dict]:
    """Stiffness factors (n, n_elements) of every crossing (a deck's: (n, n_members)), and its labels
    (location, severity, speed, seed; on a deck also girder).

    Crossing ``i`` has ``beam``'s own factors times a damage zone of
    ``zone_length`` m centred at its location (clipped to the span of
    ``L`` m), in its girder on a deck; roads vary slowest, then speeds,
    then damage cases.
    """
    from ._beam import zone_factors

    zone = config["zone_length"]
    base_f = np.asarray(beam.stiffness_factors, float)
    rows, labels = [], {"location": [], "severity": [], "speed": [], "seed": []}
    if "girders" in config:
        labels["girder"] = []
    for seed in config.get("road_seeds", [None]):
        for speed in config["speeds"]:
            for girder, loc, sev in _cases(config):
                f = base_f.copy()
                if loc is not None:
                    lo, hi = max(0.0, loc - zone / 2), min(L, loc + zone / 2)
                    f = f * np.asarray(zone_factors(beam, lo, hi, sev) if girder is None
                                       else beam.zone_factors(girder, lo, hi, sev))
                if "girder" in labels:
                    labels["girder"].append(girder)
                rows.append(f)
                labels["location"].append(loc)
                labels["severity"].append(sev)
                labels["speed"].append(speed)
                labels["seed"].append(seed)
    return np.stack(rows), labels


def _sweep_road(scenario: Scenario, seeds, label_seeds) -> tuple:
    """The sweep's road and road keys (n, 2) uint32: a ``RandomRoad`` of the base's ``[road]`` with road
    seeds (one key per crossing, of seed ``label_seeds[i]``), else the base road and ``None``."""
    if seeds is None:
        return scenario.road, None
    import jax

    from ._road import RandomRoad

    r = scenario.config["road"]
    road = RandomRoad(r["class"], r["length"], start=r["start"], dx=r["dx"], gd=r.get("gd"), n0=r["n0"],
                      waviness=r["waviness"], band=tuple(r["band"]), dn=r.get("dn"),
                      patch_length=r.get("patch_length"), track_width=r.get("track_width"))
    keys = np.stack([np.asarray(jax.random.PRNGKey(s)) for s in label_seeds]).astype(np.uint32)
    return road, keys
