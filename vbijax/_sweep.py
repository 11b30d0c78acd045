"""Batched damage-scenario sweeps: a chunked driver over ``jax.vmap(simulate)``, resumable stores.

A sweep runs ``n_scenarios`` crossings that share the beam, the vehicle type
and the integrator, and differ in stiffness factors, speed, selected vehicle
parameters and the road realisation. It is a driver, not an engine: each
chunk of ``chunk_size`` scenarios is one call of ``jax.jit(jax.vmap(f))``,
with ``f`` one ``vbijax.simulate`` that keeps only the requested channels,
the same program a user's own ``jax.jit(jax.vmap(vb.simulate))`` runs (its
batching rule, ``vbijax._batching``). On the CPU, worker processes, one
per core (``vbijax._sweep_pool``), run the chunks side by side; in this
process the chunk's batch axis is sharded over the local devices and chunks
run one after the other (two programs cannot run side by side in one
process, see ``_drive_chunks``). With ``store=PATH``
the result is a zarr store (``vbijax._sweep_store``): each finished chunk is
written, then flagged done, beside a manifest of the inputs, so an
interrupted sweep resumes where it stopped and ends bit-identical to an
uninterrupted one; while it writes, each process holds a lock on the store
(``_sweep_store.writer_lock``), so a second sweep on it is refused. In
a multi-process job (``jax.distributed.initialize()``) process ``p`` of ``P``
runs chunks ``p, p + P, …`` into the shared store.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import mmap
import warnings
from functools import partial
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
from jax.experimental import multihost_utils
from jaxtyping import ArrayLike, Float, UInt32

from . import _validate as v
from ._beam import Beam
from ._grillage import Grillage
from . import _deck_model as deck_model
from ._contact import ContactLaw, LinearContact
from ._integrator import HHT, Integrator
from ._road import Profile, RandomRoad
from ._two_track import TwoTrackRoad
from ._vehicle import Vehicle
from ._modal_basis import resolve_n_modes
from . import _sweep_store as store_format
from . import _sweep_pool as sweep_pool
from ._saveat import CHANNELS, SaveAt
from ._simulate import (_check_beam, _check_dtype, _check_points, check_deck_points, check_lane, check_saveat,
                        check_static_correction, simulate)

#: What a sweep keeps by default: the vehicle's and the midspan's accelerations.
DEFAULT_SAVEAT = SaveAt(channels=("vehicle_acceleration", "midspan_acceleration"))
#: On a deck (no midspan channels; the points are the caller's): the vehicle's accelerations.
DEFAULT_DECK_SAVEAT = SaveAt(channels=("vehicle_acceleration",))


class Constant:
    """A pytree of concrete numbers as a static argument of ``jax.jit``: hashed and compared by its
    values (tree structure, dtypes, shapes and bytes), so that equal values share one compiled
    program, in which they are constants."""

    def __init__(self, tree):
        self.tree = tree
        self._key = v.value_key(tree)
        self._hash = hash(self._key)

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return isinstance(other, Constant) and self._key == other._key

    def __reduce__(self):
        # Rebuilt from the tree, so that a worker process hashes it with its own string hashing.
        return Constant, (self.tree,)


class Program(NamedTuple):
    """The static part of a sweep's batched program: what fixes its compiled shape.

    ``outputs`` channel names; ``mapped_speed``/``mapped_road``: whether
    speeds / road keys differ per scenario (else one for the chunk, so that
    the scenarios share the drive: contact elements, shape functions, road).
    ``speed`` (m/s) the chunk's one speed, and ``vehicle`` the vehicle when
    it is hashable (plain-number fields), as compile-time constants: XLA
    then folds the vehicle's coefficients (zeros of its matrices, its
    inverse products) into the time step, which is faster than the same
    numbers passed as arguments. ``bridge``: the beam or deck as a
    ``Constant``, for the same reason, and so that ``simulate`` finds its
    undamaged eigenpairs computed once on the host (as for a caller's
    ``jit(vmap(simulate))`` closing over it); passed as an argument, a deck's
    eigensolve ran inside every chunk (a 455-DOF grillage: 1.5 s against
    0.5 s for 32 crossings). ``damaged``: whether the scenarios carry
    stiffness factors (a ``ModalBridge`` has none); ``mapped_lane``/
    ``lane_offset``: on a deck, lane offsets per scenario, else the chunk's
    one (m). The rest as in ``vbijax.simulate``.
    """

    outputs: tuple
    dt: float
    duration: float
    integrator: object
    n_modes: int | None
    dtype: object
    approach_length: float
    gravity: float
    checkpoint_every: int | None
    acceleration_output: str
    static_correction: bool
    road_spec: RandomRoad | None
    mapped_speed: bool
    mapped_road: bool
    speed: float | None = None
    vehicle: object = None
    bridge: Constant | None = None
    damaged: bool = True
    mapped_lane: bool = False
    lane_offset: float | None = 0.0


@partial(jax.jit, static_argnames=("program",))
def crossings(beam, vehicle, road, contact, points, factors, speeds, vparams, keys, lanes, *,
              program: Program) -> dict:
    """``jax.vmap`` of one ``vbijax.simulate`` over a chunk's scenarios → ``{channel: (chunk, n_t, …)}``.

    ``beam`` a beam or a deck, ``None`` where ``program.bridge`` holds it (as
    ``vehicle`` where ``program.vehicle`` does); ``factors`` (chunk, n_elements) (a grillage's
    members; (chunk, 0) for a modal bridge); ``speeds`` (chunk,) or one
    speed; ``vparams`` vehicle field → (chunk,); ``keys`` (chunk, 2) road
    keys or one; ``lanes`` (chunk,) lane offsets (m) or one; ``points``
    (n_points,) m on a beam, (n_points, 2) on a deck: the
    ``SaveAt.bridge_points``.
    """

    vehicle = program.vehicle if program.vehicle is not None else vehicle
    beam = program.bridge.tree if program.bridge is not None else beam

    def one(f, speed, vp, key, lane):
        speed = program.speed if program.speed is not None else speed
        lane = program.lane_offset if program.lane_offset is not None else lane
        veh = dataclasses.replace(vehicle, **vp) if vp else vehicle
        prof = program.road_spec.sample(key) if program.road_spec is not None else road
        saveat = SaveAt(channels=program.outputs, bridge_points=points, acceleration=program.acceleration_output)
        bridge = beam.with_stiffness_factors(f) if program.damaged else beam
        out = simulate(bridge, veh, speed=speed, dt=program.dt, road=prof,
                       integrator=program.integrator, contact=contact, approach_length=program.approach_length,
                       duration=program.duration, n_modes=program.n_modes, gravity=program.gravity,
                       dtype=program.dtype, checkpoint_every=program.checkpoint_every, saveat=saveat,
                       static_correction=program.static_correction, lane_offset=lane)
        return {name: out[name] for name in program.outputs}

    axes = (0, 0 if program.mapped_speed else None, 0, 0 if program.mapped_road else None,
            0 if program.mapped_lane else None)
    return jax.vmap(one, in_axes=axes)(factors, speeds, vparams, keys, lanes)


def _hashable(value) -> bool:
    try:
        hash(value)
    except TypeError:
        return False
    return True


def _as_batch(name, value, n, shape=()):
    arr = np.asarray(value, dtype=float)
    if arr.shape == shape:
        return np.broadcast_to(arr, (n,) + shape).copy()
    if arr.shape != (n,) + shape:
        raise ValueError(f"{name}: must be a scalar or have shape {(n,) + shape} (one per scenario), got {arr.shape}")
    return arr


def _hash_inputs(static: dict, arrays: dict) -> str:
    h = hashlib.sha256(json.dumps(static, sort_keys=True, default=str).encode())
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def _leaf_bytes(tree) -> dict:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    out = {f"config_leaf_{i}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
    return out, str(treedef)


def _check_saveat(saveat, beam):
    """The sweep's ``SaveAt`` (it must name channels; ``None``: the default of a beam or a deck) and its
    bridge points, (n_p,) m on a beam and (n_p, 2) on a deck, checked as ``simulate`` checks them."""
    deck = deck_model.is_deck(beam)
    saveat = check_saveat((DEFAULT_DECK_SAVEAT if deck else DEFAULT_SAVEAT) if saveat is None else saveat)
    if saveat.channels is None:
        raise ValueError(f"saveat.channels: a sweep stores channels; name them (one of {', '.join(CHANNELS)})")
    if np.size(saveat.sections) or {"bending_moment", "shear_force"} & set(saveat.channels):
        raise ValueError("saveat.sections: vb.sweep does not store section forces yet; run jax.vmap(vb.simulate) "
                         "with SaveAt(sections=...) for them")
    points = check_deck_points(saveat, beam) if deck else _check_points(saveat.bridge_points, beam)
    return saveat, np.asarray(points)


def _check_bridge(beam) -> None:
    if deck_model.is_deck(beam):
        return  # a deck's constructor has checked it
    if not isinstance(beam, Beam):
        raise ValueError(f"beam: must be a vb.Beam, vb.Grillage or vb.ModalBridge, got {type(beam).__name__}")
    _check_beam(beam)


def _n_factors(beam) -> int:
    """Stiffness factors per scenario: a beam's elements, a grillage's members, none for a modal bridge."""
    if isinstance(beam, Beam):
        return beam.n_elements
    return beam.n_members if isinstance(beam, Grillage) else 0


def _scenario_count(stiffness_factors, per_scenario: dict) -> int:
    """n_scenarios: the rows of ``stiffness_factors``, else the length of the first per-scenario input."""
    if stiffness_factors is not None:
        return int(np.shape(stiffness_factors)[0]) if np.ndim(stiffness_factors) == 2 else -1
    for value in per_scenario.values():
        if np.ndim(value) >= 1:
            return int(np.shape(value)[0])
    raise ValueError("stiffness_factors: without them, give at least one per-scenario input (an array of speed, "
                     "lane_offset, vehicle_params or road_keys) to set n_scenarios")


def _check_factors(beam, stiffness_factors, n: int):
    """(n, n_factors) stiffness factors in (0, 1]: the given ones, or ones (undamaged) for ``None``."""
    k = _n_factors(beam)
    if stiffness_factors is None:
        return np.ones((n, k))
    if k == 0:
        raise ValueError(f"stiffness_factors: a {type(beam).__name__} has no members to damage; pass None")
    factors = np.asarray(stiffness_factors, dtype=float)
    if factors.ndim != 2 or factors.shape[1] != k:
        raise ValueError(f"stiffness_factors: must have shape (n_scenarios, {k}), got {factors.shape}")
    if factors.shape[0] < 1:
        raise ValueError("stiffness_factors: need at least one scenario")
    v.check_range("stiffness_factors", factors, 0.0, 1.0, low_open=True)
    return factors


def _check_lanes(beam, vehicle, vparams, lane_offset, n: int):
    """(n,) lane offsets (m) on a deck, each wheel's line on its width; refused on a beam unless 0."""
    if not deck_model.is_deck(beam):
        check_lane(beam, vehicle, lane_offset)
        return np.zeros(n)
    lanes = _as_batch("lane_offset", lane_offset, n)
    v.check_finite("lane_offset", lanes)
    if {"track_width", "lateral_offsets"} & set(vparams):
        lateral = jax.vmap(lambda vp: dataclasses.replace(vehicle, **vp).lateral())(vparams)
    else:
        lateral = vehicle.lateral()
    deck_model.check_wheel_lines(beam, np.asarray(lateral), lanes)
    return lanes


def _check_scenarios(beam, vehicle, stiffness_factors, speed, vehicle_params, road, road_keys, lane_offset):
    """Per-scenario inputs, checked: ``(factors, speeds, vparams, keys, lanes)``, each with ``n_scenarios``
    rows."""
    per_scenario = {"speed": speed, "lane_offset": lane_offset, **(vehicle_params or {}),
                    "road_keys": None if road_keys is None else np.asarray(road_keys)[..., 0]}
    n = _scenario_count(stiffness_factors, per_scenario)
    factors = _check_factors(beam, stiffness_factors, n)
    n = factors.shape[0]
    speeds = _as_batch("speed", speed, n)
    v.check_positive("speed", speeds)
    vparams = {}
    for key, val in (vehicle_params or {}).items():
        if key not in {f.name for f in dataclasses.fields(vehicle)}:
            raise ValueError(f"vehicle_params: {type(vehicle).__name__} has no field {key!r}")
        vparams[key] = _as_batch(f"vehicle_params[{key!r}]", val, n)
    if vparams:
        dataclasses.replace(vehicle, **vparams)  # validates them
    if road is not None and not isinstance(road, (Profile, TwoTrackRoad, RandomRoad)):
        raise ValueError(f"road: must be None, a vb.Profile, a vb.TwoTrackRoad or a vb.RandomRoad, got "
                         f"{type(road).__name__}")
    if isinstance(road, RandomRoad):
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(0), n) if road_keys is None else road_keys)
        if keys.shape != (n, 2):
            raise ValueError(f"road_keys: must have shape ({n}, 2) (raw uint32 keys), got {keys.shape}")
        keys = keys.astype(np.uint32)
    else:
        if road_keys is not None:
            raise ValueError("road_keys: only used with road=vb.RandomRoad(...)")
        keys = np.zeros((n, 2), np.uint32)
    return factors, speeds, vparams, keys, _check_lanes(beam, vehicle, vparams, lane_offset, n)


def _run_length(beam, vehicle, vparams, speeds, road, dt: float, approach_length: float):
    """``(n_steps, n_samples)``: steps of the longest crossing, and each scenario's own sample count."""
    batched = dataclasses.replace(vehicle, **vparams) if vparams else vehicle
    offsets = np.asarray(batched.offsets(), dtype=float)
    length = float(deck_model.length(beam)) if deck_model.is_deck(beam) else float(beam.length)
    span = length + approach_length + (offsets.max(axis=0) if offsets.ndim > 1 else offsets.max())
    own = np.ceil(np.broadcast_to(span, speeds.shape) / speeds / dt - 1e-6).astype(int)
    n_steps = int(own.max())
    if road is not None:
        drawn = isinstance(road, RandomRoad)
        x0 = float(road.start) if drawn else float(np.asarray(road.x)[0])
        x1 = float(road.start + road.length) if drawn else float(np.asarray(road.x)[-1])
        far = -approach_length + speeds.max() * n_steps * dt
        near = -approach_length - float(np.max(offsets))
        if near < x0 - 1e-9 or far > x1 + 1e-9:
            raise ValueError(f"road: covers [{x0:g}, {x1:g}] m but the sweep's axles travel over [{near:g}, {far:g}] m"
                             " (all scenarios run for the longest crossing); extend it")
    return n_steps, own + 1


def _manifest(config, program: Program, road, points, chunk: int, n_steps: int, vparams, inputs, n: int):
    """The store's manifest: what the sweep computes, and a hash of every input."""
    leaf_arrays, treedef = _leaf_bytes(config)
    static = {
        "format": store_format.FORMAT, "treedef": treedef, "road": repr(road) if isinstance(road, RandomRoad) else None,
        "integrator": repr(program.integrator), "dt": program.dt, "gravity": program.gravity,
        "n_modes": program.n_modes, "dtype": program.dtype or "float64", "outputs": program.outputs,
        "bridge_points": points.tolist(), "approach_length": program.approach_length, "chunk_size": chunk,
        "n_steps": n_steps, "checkpoint_every": program.checkpoint_every, "vehicle_params": sorted(vparams),
        "acceleration_output": program.acceleration_output, "static_correction": program.static_correction,
    }
    n_chunks = -(-n // chunk)
    return {**static, "inputs_hash": _hash_inputs(static, {**inputs, **leaf_arrays}), "n_scenarios": n,
            "n_chunks": n_chunks, "channels": {o: CHANNELS[o] for o in program.outputs}}


def _open_shared_store(store, open_store):
    """Open (process 0 creates) the store's zarr group in every process of a job with ``open_store()``;
    ``None`` without a store."""
    n_proc, proc = jax.process_count(), jax.process_index()
    if n_proc > 1 and store is None:
        raise ValueError("store: a multi-process sweep needs a store shared by all processes")
    group = None
    if store is not None and proc == 0:
        group = open_store()
    if n_proc > 1:
        # The others open the store once process 0 has created it (opened at the same time, one
        # process would find the other's half-written group and refuse it).
        multihost_utils.sync_global_devices("vbijax.sweep.store")
        if proc != 0:
            group = open_store()
    return group


def _coords(vehicle, points, n: int, n_steps: int, dt: float, channels: dict) -> dict:
    """The coordinates of a sweep's channels: ``scenario`` (0 … n − 1), ``t`` (s), ``dof`` names, ``point``
    (m; on a deck the points' numbers, with ``point_x`` and ``point_y`` (m) as ``(dims, values)``)."""
    coords = {"scenario": np.arange(n), "t": dt * np.arange(n_steps + 1)}
    widths = {store_format.trailing_dim(k): s.shape[-1] for k, s in channels.items() if len(s.shape) == 3}
    names = tuple(getattr(vehicle, "dof_names", ()))
    if "dof" in widths and len(names) == widths["dof"]:
        coords["dof"] = np.array(names)
    if "point" in widths and np.ndim(points) == 2:  # a deck's (x, y): the points numbered, x and y beside
        coords["point"] = np.arange(len(points))
        coords["point_x"] = (("point",), np.asarray(points, float)[:, 0])
        coords["point_y"] = (("point",), np.asarray(points, float)[:, 1])
    elif "point" in widths:
        coords["point"] = np.asarray(points, float)
    return coords


def sweep(
    beam,
    vehicle: Vehicle,
    stiffness_factors: Float[ArrayLike, "n_scenarios n_elements"] | None,
    speed: float | Float[ArrayLike, " n_scenarios"] = 10.0,
    dt: float = 1e-3,
    road: Profile | TwoTrackRoad | RandomRoad | None = None,
    *,
    saveat: SaveAt | None = None,
    lane_offset: float | Float[ArrayLike, " n_scenarios"] = 0.0,
    vehicle_params: dict[str, Float[ArrayLike, " n_scenarios"]] | None = None,
    road_keys: UInt32[ArrayLike, "n_scenarios 2"] | None = None,
    integrator: Integrator | None = None,
    contact: ContactLaw | None = None,
    n_modes: int | str | None = "auto",
    approach_length: float = 0.0,
    gravity: float = 9.81,
    dtype=None,
    chunk_size: int = 256,
    store=None,
    progress: bool = True,
    devices=None,
    checkpoint_every: int | None = 0,
    static_correction: bool = True,
    compression: str | None = None,
    attrs: dict | None = None,
    workers: int | str = "auto",
):
    """Run a batch of crossings; returns an ``xarray.Dataset`` of the channels (scenario, t, …).

    ``beam``: a ``vb.Beam``, or a deck (``vb.Grillage``, ``vb.ModalBridge``)
    as in ``vbijax.simulate``. Scenario parameters (leading axis
    ``n_scenarios``): ``stiffness_factors`` (n_scenarios, n_elements) in
    (0, 1] (a grillage's (n_scenarios, n_members); ``None``: undamaged, the
    only choice for a modal bridge, with ``n_scenarios`` from the first
    per-scenario array below); ``speed`` m/s, scalar or (n_scenarios,);
    ``lane_offset`` m on a deck, scalar or (n_scenarios,); ``vehicle_params``
    a dict of vehicle field names to (n_scenarios,) arrays (e.g.
    ``{"body_mass": masses}``); ``road`` ``None``, a ``Profile`` or a
    ``TwoTrackRoad`` shared by all, or a ``RandomRoad`` (with
    ``track_width``: two tracks) drawn per scenario from ``road_keys``
    (n_scenarios, 2) (default: split of key 0).
    ``saveat``: the ``vbijax.SaveAt`` of every crossing, which must name its
    channels (``CHANNELS``; default ``None``: vehicle and midspan
    accelerations on a beam, vehicle accelerations on a deck), with its
    ``bridge_points`` (m on a beam, (x, y) on a deck) for the ``bridge_*``
    channels and its ``acceleration``. All scenarios run for the longest crossing;
    samples after a scenario's own end (last axle off the span) are NaN and
    ``n_samples`` (n_scenarios,) gives each one's count.

    Each chunk of ``chunk_size`` scenarios (memory ∝ chunk_size) is one call
    of ``crossings``, ``jax.vmap`` of ``vbijax.simulate``: the numbers are
    those of ``simulate`` (to round-off); a chunk is padded up to a multiple
    of the device count and the padding dropped. ``checkpoint_every`` as in
    ``vbijax.simulate``, default 0 (a sweep is forward-only). ``store``:
    directory of a resumable zarr store (see module docs and
    ``vbijax._sweep_store``); the result is then its lazy view
    (``load_sweep``), else the same Dataset in memory. ``compression``:
    ``None`` (default), ``"zstd"`` or ``"blosc"`` (zstd after a byte
    shuffle), both at level 1, for the store's channels; ``attrs``: JSON
    attributes stored with the store (``Dataset.attrs``). ``n_modes`` and
    ``static_correction`` as in ``vbijax.simulate``.

    ``workers``: processes that run the chunks, each pinned to one core
    (``vbijax._sweep_pool``): an int, 1 for this process alone, or
    ``"auto"`` (default): one per core of this process's affinity (or
    ``VBIJAX_SWEEP_WORKERS``) when the sweep has at least two chunks per
    worker and 10⁶ crossing-steps to run (each weighed by its modes ×
    contacts over the benchmark half car's, ``sweep_pool.step_work``) on
    the CPU backend in a single-process job, else 1. The workers are started on first use
    (about 1 s, then a compile each) and kept for the session
    (``vbijax.shutdown_workers``); the
    results are those of ``workers=1``. Inputs must be importable by a
    fresh interpreter (a vehicle class defined in a notebook is not): with
    ``"auto"`` such a sweep runs in this process, with a warning.
    """
    v.require_x64("sweep")
    sweep_pool.check_workers(workers)
    _check_bridge(beam)
    if not isinstance(vehicle, Vehicle):
        raise ValueError(f"vehicle: must be a vbijax vehicle, got {type(vehicle).__name__}")
    deck = deck_model.is_deck(beam)
    factors, speeds, vparams, keys, lanes = _check_scenarios(beam, vehicle, stiffness_factors, speed,
                                                             vehicle_params, road, road_keys, lane_offset)
    n = factors.shape[0]
    v.check_positive("dt", dt)
    v.check_nonnegative("approach_length", approach_length)
    chunk_size = v.check_int("chunk_size", chunk_size, 1)
    saveat, points = _check_saveat(saveat, beam)
    if compression is not None and compression not in store_format.COMPRESSIONS:
        raise ValueError(f"compression: must be None or one of {store_format.COMPRESSIONS}, got {compression!r}")
    if store is None and (compression is not None or attrs):
        raise ValueError("compression, attrs: apply to a store; give store=PATH")
    n_steps, n_samples = _run_length(beam, vehicle, vparams, speeds, road, float(dt), float(approach_length))

    devs = list(jax.local_devices() if devices is None else devices)
    chunk = -(-min(chunk_size, n) // len(devs)) * len(devs)
    modes = resolve_n_modes(n_modes, beam, float(dt))
    program = Program(
        outputs=saveat.channels, dt=float(dt), duration=n_steps * float(dt),
        integrator=HHT() if integrator is None else integrator,
        n_modes=modes, dtype=_check_dtype(dtype),
        approach_length=float(approach_length), gravity=float(gravity),
        checkpoint_every=checkpoint_every, acceleration_output=saveat.acceleration,
        static_correction=check_static_correction(static_correction, beam, modes),
        road_spec=road if isinstance(road, RandomRoad) else None,
        mapped_speed=bool(np.any(speeds != speeds[0])), mapped_road=isinstance(road, RandomRoad),
        damaged=factors.shape[1] > 0, mapped_lane=bool(np.any(lanes != lanes[0])))
    program = program._replace(speed=None if program.mapped_speed else float(speeds[0]),
                               vehicle=vehicle if _hashable(vehicle) else None, bridge=Constant(beam),
                               lane_offset=None if program.mapped_lane else float(lanes[0]))
    contact = LinearContact() if contact is None else contact
    profile = road if isinstance(road, (Profile, TwoTrackRoad)) else None
    inputs = {"stiffness_factors": factors, "speed": speeds, "road_keys": keys, "n_samples": n_samples,
              **({"lane_offset": lanes} if deck else {}),
              **{f"vehicle_params.{k}": a for k, a in vparams.items()}}
    manifest = _manifest((beam, vehicle, profile, contact), program, road, points, chunk, n_steps, vparams, inputs, n)
    # NumPy leaves throughout: the same arguments pickle to the worker processes.
    shared = (None, None if program.vehicle is not None else vehicle, profile, contact, points)
    chunk_args = _chunk_inputs(program, (factors, speeds, vparams, keys, lanes), n, chunk, devs)

    def run(i):
        return crossings(*shared, *chunk_args(i), program=program)

    kept = modes if modes is not None else (deck_model.n_available(beam) if deck else int(beam.free_dofs.size))
    remote = _Remote(workers, shared, program, chunk_args, n_steps, _in_process_only(devices, len(devs)),
                     sweep_pool.step_work(kept, len(vehicle.offsets())))

    # The chunk's output shapes, for the store's arrays: the program's own trace, which its first call reuses.
    channels = crossings.eval_shape(*shared, *chunk_args(0), program=program)
    coords = _coords(vehicle, points, n, n_steps, float(dt), channels)
    # The lock first: two sweeps never create or fill one store at the same time.
    with store_format.writer_lock(None if store is None else Path(store), jax.process_index()):
        group = _open_shared_store(store, lambda: store_format.open_for_writing(
            store, manifest, inputs, coords, channels, chunk, compression, attrs))
        results = _drive_chunks(run, manifest["n_chunks"], n, chunk, n_samples, group, progress, remote, channels)
    if jax.process_count() > 1:
        multihost_utils.sync_global_devices("vbijax.sweep")
    if group is not None:
        return load_sweep(store)
    return store_format.dataset(results, inputs, coords, manifest)


def _chunk_inputs(program: Program, scenarios, n: int, chunk: int, devs):
    """``i → (factors, speeds, vparams, keys, lanes)`` of chunk ``i`` for ``crossings``: rows ``i·chunk``
    on, padded with the last scenario; the ones the program maps per scenario, else the chunk's one;
    with several ``devs`` the scenario axis split over them and a shared value on each."""
    factors, speeds, vparams, keys, lanes = scenarios
    mesh = jax.sharding.Mesh(np.array(devs), ("batch",))
    batch = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    whole = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())

    def args(i):
        idx = np.minimum(np.arange(i * chunk, (i + 1) * chunk), n - 1)
        out = (factors[idx], speeds[idx] if program.mapped_speed else speeds[0],
               {k: a[idx] for k, a in vparams.items()}, keys[idx] if program.mapped_road else keys[0],
               lanes[idx] if program.mapped_lane else lanes[0])
        if len(devs) > 1:
            out = jax.device_put(out, (batch, batch if program.mapped_speed else whole, {k: batch for k in vparams},
                                       batch if program.mapped_road else whole,
                                       batch if program.mapped_lane else whole))
        return out

    return args


class _Remote(NamedTuple):
    """What worker processes need to run a sweep's chunks (``vbijax._sweep_pool``): the ``workers``
    argument, ``crossings``' shared arguments and program, ``chunk_args(i)``, the steps per crossing,
    why the sweep must run in this process (``None``: it need not), and a step's work in the
    benchmark's steps (``sweep_pool.step_work``)."""

    workers: int | str
    shared: tuple
    program: Program
    chunk_args: object
    n_steps: int
    in_process_only: str | None
    step_work: float = 1.0


def _in_process_only(devices, n_devices: int) -> str | None:
    """Why a sweep cannot be handed to worker processes, or ``None``."""
    if jax.default_backend() != "cpu":
        return f"it runs on the {jax.default_backend()} backend"
    if jax.process_count() > 1:
        return "it is one process of a multi-process job"
    if devices is not None or n_devices > 1:
        return "it is sharded over several devices"
    return None


def _drive_chunks(run, n_chunks: int, n: int, chunk: int, n_samples, group, progress: bool, remote: _Remote,
                  channels: dict):
    """Run this process's chunks not yet in the store; their outputs in memory or the store.

    With one worker (``remote.workers``, ``sweep_pool.resolve_workers``) the
    chunks run here, in order, one at a time: a writer thread copies each
    finished chunk out (and writes it to the store's zarr ``group``) while
    this thread computes the next one. Two programs are never run from two
    threads: jaxlib's batched LAPACK solves of the modal set-up can wait on
    each other forever (CHANGELOG). With several, worker processes run them
    (``vbijax._sweep_pool.run_chunks``) and this thread copies them out.
    Returns ``{channel: (n, n_t, …)}`` without a store (else empty: the
    chunks are in the store).
    """
    n_proc, proc = jax.process_count(), jax.process_index()
    mine = [i for i in range(n_chunks) if i % n_proc == proc]
    finished = store_format.done(group) if group is not None else np.zeros(n_chunks, bool)
    todo = [i for i in mine if not finished[i]]
    n_workers = sweep_pool.resolve_workers(remote.workers, n_chunks=len(todo),
                                           work=len(todo) * chunk * remote.n_steps * remote.step_work,
                                           in_process_only=remote.in_process_only)
    results, scratch = {}, {}
    write = store_format.chunk_writer(group) if group is not None else None

    def finish(i, out):
        out = jax.device_get(out)
        lo, hi = i * chunk, min((i + 1) * chunk, n)
        for k, a in out.items():  # the result, or one scratch buffer per channel reused by every chunk
            if k not in (scratch if write is not None else results):
                if write is not None:
                    scratch[k] = _buffer(a.shape, a.dtype)
                else:
                    results[k] = _buffer((n,) + a.shape[1:], a.dtype)
        dest = ({k: scratch[k][: hi - lo] for k in out} if write is not None else
                {k: results[k][lo:hi] for k in out})
        for k, a in out.items():
            dest[k][...] = a[: hi - lo]
            _mask_after_end(dest[k], n_samples[lo:hi])
        if write is not None:
            write(i, lo, dest)

    from tqdm.auto import tqdm

    with tqdm(total=len(mine), initial=len(mine) - len(todo), desc="sweep", unit="chunk",
              disable=not progress) as bar:
        if n_workers > 1:
            layout = {k: (s.shape, s.dtype) for k, s in channels.items()}
            try:
                sweep_pool.run_chunks(n_workers, remote.shared, remote.program, layout, todo, remote.chunk_args,
                                      finish, bar.update)
                return results
            except sweep_pool.SetupError as err:
                if remote.workers != "auto":
                    raise
                warnings.warn(f"vb.sweep: running in this process, since its worker processes cannot take this "
                              f"sweep's inputs ({err}); pass workers=1 to silence this", RuntimeWarning, stacklevel=3)
        _run_here(run, todo, finish, bar.update)
    return results


def _run_here(run, todo, finish, progress) -> None:
    """Chunks ``todo`` computed in this thread, each handed to ``finish`` in a writer thread while the
    next one computes (at most one waits to be written)."""
    with ThreadPoolExecutor(max_workers=1) as writer:
        pending = None
        for i in todo:
            out = jax.block_until_ready(run(i))
            if pending is not None:
                pending.result()
                progress()
            pending = writer.submit(finish, i, out)
        if pending is not None:
            pending.result()
            progress()


def _mask_after_end(a, counts):
    for j, c in enumerate(counts):
        a[j, c:] = np.nan


def _buffer(shape, dtype=np.float64):
    """A zeroed array of ``shape`` in its own anonymous memory map.

    Sweep outputs are large (10⁵ crossings of a half car at 1 ms: ~11 GB).
    NumPy advises the kernel to back big arrays with transparent huge pages;
    where the kernel defragments on demand for such advice (THP
    ``defrag=madvise``, the default of many distributions), the first write
    stalls in page compaction, many times longer than the write itself. A
    plain memory map gets ordinary pages, populated when it is made
    (``MAP_POPULATE`` where the OS has it): the kernel zeroes them in one
    pass, about half the cost of faulting them in one by one as the chunks
    are copied.
    """
    count = int(np.prod(shape))
    size = max(count * np.dtype(dtype).itemsize, 1)
    flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | getattr(mmap, "MAP_POPULATE", 0)
    return np.frombuffer(mmap.mmap(-1, size, flags=flags), dtype=dtype, count=count).reshape(shape)


def load_sweep(path):
    """A finished sweep store as a lazy ``xarray.Dataset`` (``vbijax._sweep_store`` gives the layout).

    Data variables: the output channels (scenario, t, …); coordinates: the
    scenario parameters (``stiffness_factors``, ``speed``, ``n_samples``,
    ``road_keys``, ``vehicle_params.*``), ``t`` (s), ``dof`` and ``point``;
    ``attrs["vbijax"]``: the manifest. Nothing but the index coordinates is
    read on opening: indexing one scenario reads one inner chunk of each
    channel (≤ 1 MiB). ``xarray.open_zarr(path)`` reads the same store
    without vbijax. Refuses an incomplete store and one of another format.
    """
    return store_format.load(Path(path))
