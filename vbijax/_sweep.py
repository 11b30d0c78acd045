"""Batched damage-scenario sweeps: chunked ``vmap``, device sharding, resumable stores.

A sweep runs ``n_scenarios`` crossings that share the beam, the vehicle type
and the integrator, and differ in stiffness factors, speed, selected vehicle
parameters and the road realisation. Scenarios go through the simulator in
chunks of ``chunk_size`` (bounded memory), each chunk two jitted calls (the
``vmap``-ed set-up, then the time loop) whose batch axis is sharded over the
local devices; on a CPU the time loops of ``workers`` chunks run side by side
in threads, one core each. Only the requested output channels are kept per
step. With ``store=PATH`` each finished chunk is
written atomically (temporary file + rename) beside a manifest of the inputs,
so an interrupted sweep resumes where it stopped and ends bit-identical to an
uninterrupted one. In a multi-process job (``jax.distributed.initialize()``)
process ``p`` of ``P`` runs chunks ``p, p + P, …`` into the shared store.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import mmap
import os
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils

from . import _validate as v
from ._beam import Beam, interpolate, undamaged_eigen
from ._compile import jit
from ._contact import LinearContact
from ._integrator import HHT, _AlphaMethod, equilibrium_acceleration
from ._io import _atomic_write
from ._road import Profile, RandomRoad
from ._simulate import TRAILING_MAX_MODES, _check_beam, _check_dtype, check_acceleration_output, integrate, prepare
from ._small import matvec
from ._vehicle import MovingVehicle

FORMAT = "vbijax-sweep/1"

#: Output channels and what they hold per step (n_t leading axis added).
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
}


def _emitter(outputs, system, stepper, shapes_mid, shapes_pts, acceleration_output):
    def emit(s):
        if acceleration_output == "equilibrium":
            s = equilibrium_acceleration(system, stepper, s)
        out = {}
        for name in outputs:
            if name == "vehicle_acceleration":
                out[name] = s.ydd
            elif name == "vehicle_velocity":
                out[name] = s.yd
            elif name == "vehicle_displacement":
                out[name] = s.y
            elif name == "contact_force":
                out[name] = s.p
            elif name == "contact_displacement":
                out[name] = s.gap + matvec(system.contact_matrix, s.y)
            else:
                field, where = name.split("_")
                q = {"acceleration": s.qdd, "velocity": s.qd, "displacement": s.q}[where]
                out[name] = matvec(shapes_mid, q)[0] if field == "midspan" else matvec(shapes_pts, q)
        return out

    return emit


#: Set-up fields that do not depend on the bridge's damage: the vehicle's and its tyres' (with Δt),
#: and the span length; the same for every scenario of a chunk with one vehicle.
_VEHICLE_STEPPER = ("dt", "flex_vehicle", "vehicle_acceleration", "vehicle_acceleration_load", "vehicle_gain",
                    "vehicle_equilibrium", "vehicle_equilibrium_load")
_VEHICLE_SYSTEM = ("length", "vehicle_mass", "vehicle_damping", "vehicle_stiffness", "contact_matrix",
                   "tyre_stiffness", "tyre_damping", "static_load", "static_compression")

_SETUP_STATIC = ("integrator", "road_spec", "n_steps", "n_modes", "dtype", "scenario_last", "shared_drive")
_LOOP_STATIC = ("integrator", "outputs", "checkpoint_every", "acceleration_output", "scenario_last", "shared_drive")

@partial(jit, static_argnames=_SETUP_STATIC)
def _setup_chunk(beam, vehicle, road, contact, start, dt, gravity, points, undamaged, factors, speeds, vparams, keys, *,
                 integrator, road_spec, n_steps, n_modes, dtype, scenario_last, shared_drive):
    """A chunk's per-scenario set-up (modes, factorisation, start state, drive), ``vmap``-ed.

    Returns ``(system, stepper, state0, shapes, rest)``; with
    ``scenario_last`` every array has its scenario axis moved last (the
    drive ``rest`` too unless ``shared_drive``, when it is one for all).
    """

    def setup(f, speed, vp, key):
        b = dataclasses.replace(beam, stiffness_factors=f)
        veh = dataclasses.replace(vehicle, **vp) if vp else vehicle
        prof = road_spec.sample(key) if road_spec is not None else road
        moving = (MovingVehicle(veh, speed, start, 0.0),)
        system, stepper, state0, rest, *_ = prepare(
            b, moving, prof, contact, dt, gravity, integrator=integrator, n_steps=n_steps, n_modes=n_modes,
            dtype=dtype, undamaged=undamaged)
        pts = jnp.concatenate([jnp.atleast_1d(b.length / 2), points])
        shapes = interpolate(system.mode_shapes, pts, b.length, b.n_elements).astype(system.mode_shapes.dtype)
        return (system, stepper, state0, shapes), rest

    per = None if shared_drive else 0
    (system, stepper, state0, shapes), rest = jax.vmap(
        setup, in_axes=(0, per, 0, per), out_axes=(0, per))(factors, speeds, vparams, keys)
    if scenario_last:
        system, stepper, state0, shapes = jax.tree_util.tree_map(
            lambda a: jnp.moveaxis(a, 0, -1), (system, stepper, state0, shapes))
        if not vparams:
            # One vehicle for the chunk: its coefficients are the same for every scenario. Kept
            # once (a trailing axis of 1 that broadcasts) instead of once per scenario, they are
            # not streamed through memory at every step.
            stepper = stepper._replace(**{f: getattr(stepper, f)[..., :1] for f in _VEHICLE_STEPPER})
            system = dataclasses.replace(system, **{f: getattr(system, f)[..., :1] for f in _VEHICLE_SYSTEM})
        if not shared_drive:
            rest = jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, 0, -1), rest)  # (n_t, …, chunk)
    return system, stepper, state0, shapes, rest


@partial(jit, static_argnames=_LOOP_STATIC)
def _loop_chunk(system, stepper, state0, shapes, rest, *, integrator, outputs, checkpoint_every,
                acceleration_output, scenario_last, shared_drive):
    """A chunk's time loop → dict of requested channels, (chunk, n_steps + 1, …) each.

    With ``scenario_last`` (up to ``TRAILING_MAX_MODES`` bridge modes,
    decided by ``sweep``) one loop steps the whole chunk (see
    ``vbijax._small``), each operation an elementwise loop over
    scenarios. With more modes the loop itself is vmapped with a drive per
    scenario (measured 85 against 47 crossings/s scenario-last with a shared
    drive, all 99 modes of the seed beam).
    """

    def loop(system, stepper, state0, shapes, rest):
        emit = _emitter(outputs, system, stepper, shapes[:1], shapes[1:], acceleration_output)
        return integrate(integrator, system, stepper, state0, rest, emit, checkpoint_every)

    if not scenario_last:
        per = None if shared_drive else 0
        return jax.vmap(loop, in_axes=(0, 0, 0, 0, per))(system, stepper, state0, shapes, rest)
    hist = loop(system, stepper, state0, shapes, rest)
    return jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, -1, 0), hist)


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


def _atomic_savez(path: Path, **arrays) -> None:
    _atomic_write(path, lambda fh: np.savez(fh, **arrays))


def _atomic_write_text(path: Path, text: str) -> None:
    _atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _chunk_path(store: Path, i: int) -> Path:
    return store / f"chunk_{i:06d}.npz"


def _open_store(store, manifest: dict, inputs: dict) -> Path:
    store = Path(store)
    if store.exists() and not store.is_dir():
        raise ValueError(f"store: {store} exists and is a file; give a directory path")
    mpath = store / "manifest.json"
    if mpath.exists():
        try:
            old = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"store: cannot read {mpath}: {exc}") from None
        if old.get("format") != FORMAT or old.get("inputs_hash") != manifest["inputs_hash"]:
            raise ValueError(
                f"store: {store} holds a sweep of different inputs (manifest hash {old.get('inputs_hash', '?')[:12]}…,"
                f" this sweep {manifest['inputs_hash'][:12]}…); use another path or delete the store")
        return store
    if store.exists() and any(store.iterdir()):
        raise ValueError(f"store: {store} is a non-empty directory without a vbijax manifest")
    store.mkdir(parents=True, exist_ok=True)
    _atomic_savez(store / "inputs.npz", **inputs)
    _atomic_write_text(mpath, json.dumps(manifest, indent=1, sort_keys=True))
    return store


def sweep(
    beam: Beam,
    vehicle,
    stiffness_factors,
    speed=10.0,
    dt=1e-3,
    road=None,
    *,
    outputs=("vehicle_acceleration", "midspan_acceleration"),
    vehicle_params: dict | None = None,
    road_keys=None,
    bridge_points=(),
    integrator: _AlphaMethod | None = None,
    contact=None,
    n_modes: int | None = None,
    approach_length=0.0,
    gravity=9.81,
    dtype=None,
    chunk_size: int = 256,
    store=None,
    progress: bool = True,
    devices=None,
    workers: int | None = None,
    checkpoint_every: int | None = 0,
    acceleration_output: str = "equilibrium",
) -> dict:
    """Run a batch of crossings; returns ``{channel: (n_scenarios, n_t, …)}`` plus ``t`` and ``n_samples``.

    Scenario parameters (leading axis ``n_scenarios``): ``stiffness_factors``
    (n_scenarios, n_elements) in (0, 1]; ``speed`` m/s, scalar or
    (n_scenarios,); ``vehicle_params`` a dict of vehicle field names to
    (n_scenarios,) arrays (e.g. ``{"body_mass": masses}``); ``road`` ``None``,
    a ``Profile`` shared by all, or a ``RandomRoad`` drawn per
    scenario from ``road_keys`` (n_scenarios, 2) (default: split of key 0).
    ``outputs`` names channels of ``CHANNELS``; ``bridge_points`` (m) for
    the ``bridge_*`` channels. All scenarios run for the longest crossing;
    samples after a scenario's own end (last axle off the span) are NaN and
    ``n_samples`` (n_scenarios,) gives each one's count.

    ``chunk_size`` scenarios per call (memory ∝ chunk_size; 128–512 keep a
    step's working set in a 2 MB L2 cache with 12 modes); a chunk is padded
    up to a multiple of the device count and the padding dropped.
    ``workers``: chunks whose time loops run at once in threads (default: the
    CPU cores on a single CPU device, else 1); the results do not depend on it.
    ``checkpoint_every`` as in ``vbijax.simulate``, default 0 (one
    plain scan: a sweep is forward-only, and the blocks of the reverse-mode
    checkpointing cost ~20 % of a forward step). ``store``: directory for a
    resumable run (see module docs).
    ``acceleration_output`` as in ``vbijax.simulate``.
    """
    v.require_x64("sweep")
    if not isinstance(beam, Beam):
        raise ValueError(f"beam: must be a vb.Beam, got {type(beam).__name__}")
    if not hasattr(vehicle, "as_linear"):
        raise ValueError(f"vehicle: must be a vbijax vehicle, got {type(vehicle).__name__}")
    _check_beam(beam)
    factors = np.asarray(stiffness_factors, dtype=float)
    if factors.ndim != 2 or factors.shape[1] != beam.n_elements:
        raise ValueError(f"stiffness_factors: must have shape (n_scenarios, {beam.n_elements}), got {factors.shape}")
    n = factors.shape[0]
    if n < 1:
        raise ValueError("stiffness_factors: need at least one scenario")
    v.check_range("stiffness_factors", factors, 0.0, 1.0, low_open=True)
    speeds = _as_batch("speed", speed, n)
    v.check_positive("speed", speeds)
    v.check_positive("dt", dt)
    v.check_nonnegative("approach_length", approach_length)
    chunk_size = v.check_int("chunk_size", chunk_size, 1)
    outputs = tuple(outputs)
    if not outputs:
        raise ValueError("outputs: name at least one channel")
    for name in outputs:
        if name not in CHANNELS:
            raise ValueError(f"outputs: unknown channel {name!r}; allowed: {', '.join(CHANNELS)}")
    if len(set(outputs)) != len(outputs):
        raise ValueError(f"outputs: channels repeated in {outputs!r}")
    points = np.atleast_1d(np.asarray(bridge_points, dtype=float))
    if any(o.startswith("bridge_") for o in outputs) and points.size == 0:
        raise ValueError("bridge_points: give positions (m) for the bridge_* channels")
    L = float(beam.length)
    if points.size and not np.all((points >= 0) & (points <= L)):
        raise ValueError(f"bridge_points: must lie in [0, {L:g}] m, got {points.tolist()}")
    vparams = {}
    for key, val in (vehicle_params or {}).items():
        if key not in {f.name for f in dataclasses.fields(vehicle)}:
            raise ValueError(f"vehicle_params: {type(vehicle).__name__} has no field {key!r}")
        vparams[key] = _as_batch(f"vehicle_params[{key!r}]", val, n)
    batched_vehicle = dataclasses.replace(vehicle, **vparams) if vparams else vehicle  # validates them
    if road is not None and not isinstance(road, (Profile, RandomRoad)):
        raise ValueError(f"road: must be None, a vb.Profile or a vb.RandomRoad, got {type(road).__name__}")
    if isinstance(road, RandomRoad):
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(0), n) if road_keys is None else road_keys)
        if keys.shape != (n, 2):
            raise ValueError(f"road_keys: must have shape ({n}, 2) (raw uint32 keys), got {keys.shape}")
        keys = keys.astype(np.uint32)
    else:
        if road_keys is not None:
            raise ValueError("road_keys: only used with road=vb.RandomRoad(...)")
        keys = np.zeros((n, 2), np.uint32)
    integrator = HHT() if integrator is None else integrator
    contact = LinearContact() if contact is None else contact
    dtype = _check_dtype(dtype)
    check_acceleration_output(acceleration_output)

    # Run length: the longest crossing; each scenario's own sample count.
    offsets = np.asarray(batched_vehicle.offsets(), dtype=float)
    span = L + approach_length + (offsets.max(axis=0) if offsets.ndim > 1 else offsets.max())
    t_end = np.broadcast_to(span, (n,)) / speeds
    own = np.ceil(t_end / float(dt) - 1e-6).astype(int)
    n_steps = int(own.max())
    n_samples = own + 1
    if isinstance(road, (Profile, RandomRoad)):
        x0 = float(road.x[0]) if isinstance(road, Profile) else float(road.start)
        x1 = float(road.x[-1]) if isinstance(road, Profile) else float(road.start + road.length)
        far = -approach_length + speeds.max() * n_steps * float(dt)
        near = -approach_length - float(np.max(offsets))
        if near < x0 - 1e-9 or far > x1 + 1e-9:
            raise ValueError(f"road: covers [{x0:g}, {x1:g}] m but the sweep's axles travel over [{near:g}, {far:g}] m"
                             " (all scenarios run for the longest crossing); extend it")

    devs = list(jax.local_devices() if devices is None else devices)
    n_dev = len(devs)
    workers = _check_workers(workers, devs)
    padded_chunk = -(-min(chunk_size, n) // n_dev) * n_dev
    n_chunks = -(-n // padded_chunk)

    config = (beam, vehicle, road if isinstance(road, Profile) else None, contact)
    leaf_arrays, treedef = _leaf_bytes(config)
    static = {
        "format": FORMAT, "treedef": treedef, "road": repr(road) if isinstance(road, RandomRoad) else None,
        "integrator": repr(integrator), "dt": float(dt), "gravity": float(gravity), "n_modes": n_modes,
        "dtype": dtype or "float64", "outputs": outputs, "bridge_points": points.tolist(),
        "approach_length": float(approach_length), "chunk_size": padded_chunk, "n_steps": n_steps,
        "checkpoint_every": checkpoint_every, "vehicle_params": sorted(vparams),
        "acceleration_output": acceleration_output,
    }
    inputs = {"stiffness_factors": factors, "speed": speeds, "road_keys": keys, "n_samples": n_samples,
              **{f"vehicle_params.{k}": a for k, a in vparams.items()}}
    manifest = {**static, "inputs_hash": _hash_inputs(static, {**inputs, **leaf_arrays}), "n_scenarios": n,
                "n_chunks": n_chunks, "channels": {o: CHANNELS[o] for o in outputs}}
    n_proc, proc = jax.process_count(), jax.process_index()
    if n_proc > 1 and store is None:
        raise ValueError("store: a multi-process sweep needs a store shared by all processes")
    store_path = None
    if store is not None and proc == 0:
        store_path = _open_store(store, manifest, inputs)
    if n_proc > 1:
        # The others open the store once process 0 has created it (opened at the same time, one
        # process would find the other's half-written directory and refuse it).
        multihost_utils.sync_global_devices("vbijax.sweep.store")
        if proc != 0:
            store_path = _open_store(store, manifest, inputs)

    mesh = jax.sharding.Mesh(np.array(devs), ("batch",))
    batch_sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    shared = (beam, vehicle, road if isinstance(road, Profile) else None, contact, -float(approach_length),
              v.as_float(dt), v.as_float(gravity), jnp.asarray(points), undamaged_eigen(beam))
    # One drive (contact elements, shape functions, road) for every scenario when they share it and
    # the scenario axis goes last (vmapped, a gather from shared indices was measured 2× slower).
    scenario_last = (beam.free_dofs.size if n_modes is None else n_modes) <= TRAILING_MAX_MODES
    shared_drive = bool(scenario_last and np.all(speeds == speeds[0]) and not isinstance(road, RandomRoad)
                        and offsets.ndim == 1)
    layout = dict(scenario_last=scenario_last, shared_drive=shared_drive)
    setup_kw = dict(integrator=integrator, road_spec=road if isinstance(road, RandomRoad) else None,
                    n_steps=n_steps, n_modes=n_modes, dtype=dtype, **layout)
    loop_kw = dict(integrator=integrator, outputs=outputs, checkpoint_every=checkpoint_every,
                   acceleration_output=acceleration_output, **layout)
    t_grid = float(dt) * np.arange(n_steps + 1)

    mine = [i for i in range(n_chunks) if i % n_proc == proc]
    todo = [i for i in mine if store_path is None or not _chunk_path(store_path, i).exists()]
    results, scratch = {}, {}

    def setup(i):
        lo = i * padded_chunk
        idx = np.minimum(np.arange(lo, lo + padded_chunk), n - 1)  # pad with the last scenario
        args = jax.device_put((factors[idx], {k: a[idx] for k, a in vparams.items()}), batch_sharding)
        speed_i, keys_i = (speeds[0], keys[0]) if shared_drive else jax.device_put((speeds[idx], keys[idx]),
                                                                                   batch_sharding)
        return jax.block_until_ready(_setup_chunk(*shared, args[0], speed_i, args[1], keys_i, **setup_kw))

    def loop(prepared):
        return jax.device_get(_loop_chunk(*prepared, **loop_kw))

    def finish(i, out):
        lo, hi = i * padded_chunk, min((i + 1) * padded_chunk, n)
        if store_path is not None:  # one scratch buffer per channel, reused by every chunk
            dest = {k: scratch.setdefault(k, _buffer(a.shape))[: hi - lo] for k, a in out.items()}
        else:
            dest = {k: results.setdefault(k, _buffer((n,) + a.shape[1:]))[lo:hi] for k, a in out.items()}
        for k, a in out.items():
            dest[k][...] = a[: hi - lo]
            _mask_after_end(dest[k], n_samples[lo:hi])
        if store_path is not None:
            _atomic_savez(_chunk_path(store_path, i), **dest)

    from tqdm.auto import tqdm

    with tqdm(total=len(mine), initial=len(mine) - len(todo), desc="sweep", unit="chunk",
              disable=not progress) as bar, ThreadPoolExecutor(max_workers=workers) as pool:
        # Waves of `workers` chunks: their set-ups one after the other, then their time loops side
        # by side, one thread each, while this thread writes out the wave before. Set-ups run alone
        # because two at once were slower than one after the other (5300 against 2900-3500
        # scenarios/s) and because jaxlib 0.10's batched LAPACK kernels (Cholesky, triangular
        # solves) wait on XLA's thread pool from inside it, so that two at once can wedge. Each
        # chunk's numbers are those of the chunk run alone; memory stays ∝ 2 × workers × chunk_size.
        def write_out(done):
            for i, out in done:
                finish(i, out)
                bar.update()

        done = []
        for w in range(0, len(todo), workers):
            wave = todo[w:w + workers]
            prepared = [setup(i) for i in wave]
            futures = [pool.submit(loop, prep) for prep in prepared]
            del prepared  # each set-up's arrays go as soon as its loop has run
            write_out(done)
            done = [(i, fut.result()) for i, fut in zip(wave, futures)]
        write_out(done)

    if n_proc > 1:
        multihost_utils.sync_global_devices("vbijax.sweep")
    if store_path is not None:
        return load_sweep(store_path)
    return {**{k: results[k] for k in outputs}, "t": t_grid, "n_samples": n_samples}


def _check_workers(workers, devs) -> int:
    """Chunks whose time loops run at once: ``workers``, or by default one per CPU core on a single CPU device.

    XLA runs a program's time loop on one core at a time; two programs
    called from two threads run side by side (two chunk loops of the seed
    half car took 127 ms together against 155 ms for one alone on the 2-core
    development machine). On accelerators, and with several host devices
    (already one program per device), the default is 1.
    """
    if workers is None:
        if len(devs) == 1 and devs[0].platform == "cpu":
            return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
        return 1
    return v.check_int("workers", workers, 1)


def _mask_after_end(a, counts):
    for j, c in enumerate(counts):
        a[j, c:] = np.nan


def _buffer(shape, dtype=np.float64):
    """A zeroed array of ``shape`` in its own anonymous memory map.

    Sweep outputs are large (10⁵ crossings of a half car at 1 ms: ~11 GB).
    NumPy advises the kernel to back big arrays with transparent huge pages;
    where the kernel defragments on demand for such advice (THP
    ``defrag=madvise``, the default of many distributions), the first write
    stalls in page compaction: measured 1.0 s to fill 89 MB against 0.04 s
    without the advice on the development machine. A plain memory map gets
    ordinary pages.
    """
    count = int(np.prod(shape))
    size = max(count * np.dtype(dtype).itemsize, 1)
    return np.frombuffer(mmap.mmap(-1, size), dtype=dtype, count=count).reshape(shape)


def load_sweep(path) -> dict:
    """Read a finished sweep store: the output channels (n_scenarios, n_t, …),
    ``t``, ``n_samples``, the scenario parameters (``stiffness_factors``,
    ``speed``, ``road_keys``, ``vehicle_params.*``) and the ``manifest``."""
    store = Path(path)
    mpath = store / "manifest.json"
    if not mpath.is_file():
        raise ValueError(f"store: no sweep manifest at {mpath}")
    manifest = json.loads(mpath.read_text(encoding="utf-8"))
    if manifest.get("format") != FORMAT:
        raise ValueError(f"store: {store} is not a {FORMAT} store")
    missing = [i for i in range(manifest["n_chunks"]) if not _chunk_path(store, i).exists()]
    if missing:
        raise ValueError(f"store: {store} is incomplete ({len(missing)} of {manifest['n_chunks']} chunks missing); "
                         "rerun the same sweep to finish it")
    with np.load(store / "inputs.npz", allow_pickle=False) as f:
        inputs = {k: f[k] for k in f.files}
    out, lo = {}, 0
    for i in range(manifest["n_chunks"]):
        with np.load(_chunk_path(store, i), allow_pickle=False) as f:
            for k in manifest["outputs"]:
                a = f[k]
                dest = out.setdefault(k, _buffer((manifest["n_scenarios"],) + a.shape[1:], a.dtype))
                dest[lo:lo + a.shape[0]] = a
        lo += a.shape[0]
    t = manifest["dt"] * np.arange(manifest["n_steps"] + 1)
    return {**out, "t": t, **inputs, "manifest": manifest}
