"""vb.sweep: agreement with simulate, chunking, resumable stores, sharding, bad input."""

import fcntl
import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from conftest import HC_VEHICLE

SMALL = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=12, damping_ratio=0.03)
ROAD = vb.RandomRoad("A", length=50.0, start=-7.0)


@pytest.fixture(scope="module")
def setup():
    beam = vb.Beam.uniform(**SMALL)
    veh = vb.HalfCar(**HC_VEHICLE)
    n = 7
    factors = np.asarray(1 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (n, 12)))
    speeds = np.linspace(8.0, 12.0, n)
    masses = np.linspace(11000.0, 13000.0, n)
    return beam, veh, factors, speeds, masses


def _kw(setup):
    beam, veh, factors, speeds, masses = setup
    return dict(speed=speeds, dt=2e-3, road=ROAD, vehicle_params={"body_mass": masses}, chunk_size=3,
                saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration", "contact_force")),
                progress=False)


@pytest.mark.slow
def test_sweep_matches_simulate(setup):
    beam, veh, factors, speeds, masses = setup
    out = vb.sweep(beam, veh, factors, **_kw(setup))
    keys = jax.random.split(jax.random.PRNGKey(0), len(speeds))
    assert out["vehicle_acceleration"].shape[:2] == (7, out["t"].size)
    for i in (0, 4, 6):
        import dataclasses

        res = vb.simulate(beam.with_stiffness_factors(factors[i]), dataclasses.replace(veh, body_mass=masses[i]),
                          speed=speeds[i], dt=2e-3, road=ROAD.sample(keys[i]))
        n = int(out["n_samples"][i])
        assert n == res.t.size
        # Same arithmetic up to the run length and checkpoint blocks: round-off only.
        for got, ref in ((out["vehicle_acceleration"][i, :n], res.vehicle_acceleration),
                         (out["midspan_acceleration"][i, :n], res.bridge_acceleration(SMALL["length"] / 2))):
            ref = np.asarray(ref)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(out["contact_force"][i, :n], res.contact_force, rtol=1e-10)
        assert np.all(np.isnan(out["vehicle_acceleration"][i, n:]))


@pytest.mark.slow
@pytest.mark.parametrize("contact", [vb.LinearContact(), vb.SmoothContact()])
def test_shared_drive_sweep_matches_simulate(setup, contact):
    # One speed and one road: the chunk shares contact elements, shape functions and road.
    beam, veh, factors, _, _ = setup
    road = ROAD.sample(jax.random.PRNGKey(3))
    out = vb.sweep(beam, veh, factors[:4], speed=9.0, dt=2e-3, road=road, contact=contact, chunk_size=3,
                   saveat=vb.SaveAt(channels=("vehicle_acceleration", "contact_force", "bridge_displacement"),
                                    bridge_points=(5.0,)),
                   progress=False)
    for i in (0, 3):
        res = vb.simulate(beam.with_stiffness_factors(factors[i]), veh, speed=9.0, dt=2e-3, road=road,
                          contact=contact)
        ref = np.asarray(res.vehicle_acceleration)
        np.testing.assert_allclose(out["vehicle_acceleration"][i], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(out["contact_force"][i], res.contact_force, rtol=1e-10)
        ref = np.asarray(res.bridge_displacement(np.array([5.0])))
        np.testing.assert_allclose(out["bridge_displacement"][i], ref, rtol=0, atol=1e-9 * np.abs(ref).max())


@pytest.mark.slow
def test_vmapped_loop_for_large_bases_matches_simulate(setup, monkeypatch):
    # Above TRAILING_MAX_MODES simulate's loop is vmapped (scenario axis first).
    from vbijax import _simulate

    monkeypatch.setattr(_simulate, "TRAILING_MAX_MODES", 4)
    beam, veh, factors, _, _ = setup
    road = ROAD.sample(jax.random.PRNGKey(4))
    out = vb.sweep(beam, veh, factors[:3], speed=10.0, dt=2e-3, road=road, n_modes=9, chunk_size=2,
                   saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration")), progress=False)
    for i in (0, 2):
        res = vb.simulate(beam.with_stiffness_factors(factors[i]), veh, speed=10.0, dt=2e-3, road=road, n_modes=9)
        for got, ref in ((out["vehicle_acceleration"][i], res.vehicle_acceleration),
                         (out["midspan_acceleration"][i], res.bridge_acceleration(SMALL["length"] / 2))):
            ref = np.asarray(ref)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


_CRASH = textwrap.dedent("""
    import os, signal, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import vbijax as vb
    from vbijax import _sweep_store
    sys.path.insert(0, {tests!r})
    from test_sweep import ROAD, SMALL, HC_VEHICLE
    d = np.load({inputs!r})
    real = _sweep_store.chunk_writer
    def chunk_writer(group):
        write = real(group)
        def killing(i, lo, arrays):
            if i < 2:
                return write(i, lo, arrays)
            # Chunk 2: one channel's data on disk, its flag not set, then the kill.
            group["vehicle_acceleration"][lo:lo + 2] = arrays["vehicle_acceleration"]
            os.kill(os.getpid(), signal.SIGKILL)
        return killing
    _sweep_store.chunk_writer = chunk_writer
    vb.sweep(vb.Beam.uniform(**SMALL), vb.HalfCar(**HC_VEHICLE), d["factors"], speed=d["speeds"], dt=2e-3,
             road=ROAD, vehicle_params={{"body_mass": d["masses"]}}, chunk_size=2, store={store!r},
             saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration", "contact_force")),
             progress=False)
""")


@pytest.mark.slow
def test_store_resumes_after_sigkill_bit_identical(setup, tmp_path):
    beam, veh, factors, speeds, masses = setup
    kw = {**_kw(setup), "chunk_size": 2}
    np.savez(tmp_path / "in.npz", factors=factors, speeds=speeds, masses=masses)
    store = tmp_path / "store"
    script = _CRASH.format(tests=str(Path(__file__).parent), inputs=str(tmp_path / "in.npz"), store=str(store))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    import zarr

    assert zarr.open_group(store, mode="r")["chunk_done"][...].tolist() == [True, True, False, False]
    with pytest.raises(ValueError, match=r"incomplete \(2 of 4 chunks missing\)"):
        vb.load_sweep(store)
    resumed = vb.sweep(beam, veh, factors, **kw, store=store)
    fresh = vb.sweep(beam, veh, factors, **kw)
    for name in kw["saveat"].channels:
        assert np.array_equal(resumed[name], fresh[name], equal_nan=True), name
    # The store is plain zarr: xarray reads it without vbijax, scenario parameters as coordinates.
    import xarray as xr

    plain = xr.open_zarr(store, consolidated=False, chunks=None)
    np.testing.assert_array_equal(plain["stiffness_factors"], factors)
    np.testing.assert_array_equal(plain["speed"], speeds)
    np.testing.assert_array_equal(plain["vehicle_params.body_mass"], masses)
    assert plain["vehicle_acceleration"].dims == ("scenario", "t", "dof")
    assert list(plain["dof"].values) == list(veh.dof_names)
    assert np.array_equal(plain["contact_force"].values, fresh["contact_force"].values, equal_nan=True)
    assert resumed.attrs["vbijax"]["n_scenarios"] == 7
    # A store from different inputs is refused, never mixed.
    with pytest.raises(ValueError, match="store: .* holds a sweep of different inputs"):
        vb.sweep(beam, veh, factors * 0.99, **kw, store=store)
    with pytest.raises(ValueError, match="store: .* is a file"):
        vb.sweep(beam, veh, factors, **kw, store=tmp_path / "in.npz")
    # The killed sweep's lock died with it (it resumed above); a live writer's lock is refused.
    with open(tmp_path / "store.writer.0.lock", "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.truncate(0)
        held.write("pid 1 on elsewhere")
        held.flush()
        with pytest.raises(ValueError, match=r"store: .* is being written by another sweep \(pid 1 on elsewhere"):
            vb.sweep(beam, veh, factors, **kw, store=store)
    # A store of another format version is refused by name, by the reader and the writer.
    meta = json.loads((store / "zarr.json").read_text())
    meta["attributes"]["vbijax"]["format"] = "vbijax-sweep/0"
    (store / "zarr.json").write_text(json.dumps(meta))
    old = tmp_path / "old"  # the NumPy-files store of format 1
    old.mkdir()
    (old / "manifest.json").write_text(json.dumps({"format": "vbijax-sweep/1"}))
    for path, version in ((store, 0), (old, 1)):
        for call in (lambda: vb.load_sweep(path), lambda: vb.sweep(beam, veh, factors, **kw, store=path)):
            with pytest.raises(ValueError, match=f"store: .* is in format 'vbijax-sweep/{version}'; this vbijax reads"):
                call()


_TWO_DEVICES = textwrap.dedent("""
    import os
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np, sys
    import vbijax as vb
    sys.path.insert(0, {tests!r})
    from test_sweep import ROAD, SMALL, HC_VEHICLE
    assert len(jax.devices()) == 2
    d = np.load({inputs!r})
    out = vb.sweep(vb.Beam.uniform(**SMALL), vb.HalfCar(**HC_VEHICLE), d["factors"], speed=d["speeds"], dt=2e-3,
                   road=ROAD, vehicle_params={{"body_mass": d["masses"]}}, chunk_size=3,
                   saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration", "contact_force")),
                   progress=False)
    np.savez({result!r}, **{{k: out[k] for k in ("vehicle_acceleration", "midspan_acceleration", "contact_force")}})
    # One speed for all: the chunk's shared speed is put on both devices whole, not split.
    shared = vb.sweep(vb.Beam.uniform(**SMALL), vb.HalfCar(**HC_VEHICLE), d["factors"][:4], speed=9.0, dt=2e-3,
                      road=ROAD.sample(jax.random.PRNGKey(3)), chunk_size=3, progress=False)
    np.save({shared!r}, shared["vehicle_acceleration"].values)
""")


@pytest.mark.slow
def test_two_devices_identical_to_one(setup, tmp_path):
    beam, veh, factors, speeds, masses = setup
    np.savez(tmp_path / "in.npz", factors=factors, speeds=speeds, masses=masses)
    script = _TWO_DEVICES.format(tests=str(Path(__file__).parent), inputs=str(tmp_path / "in.npz"),
                                 result=str(tmp_path / "two.npz"), shared=str(tmp_path / "shared.npy"))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    one = vb.sweep(beam, veh, factors, **_kw(setup))
    # Each device compiles for its own share of the chunk (2 of 4 padded
    # scenarios here), so XLA may vectorise differently: equal to round-off.
    with np.load(tmp_path / "two.npz") as two:
        for name in two.files:
            ref = one[name]
            np.testing.assert_allclose(two[name], ref, rtol=0, atol=1e-10 * np.nanmax(np.abs(ref)), equal_nan=True)
            assert np.array_equal(np.isnan(two[name]), np.isnan(ref))
    ref = vb.sweep(beam, veh, factors[:4], speed=9.0, dt=2e-3, road=ROAD.sample(jax.random.PRNGKey(3)), chunk_size=3,
                   progress=False)["vehicle_acceleration"].values
    np.testing.assert_allclose(np.load(tmp_path / "shared.npy"), ref, rtol=0, atol=1e-10 * np.abs(ref).max())


_PROCESS = textwrap.dedent("""
    import jax, sys
    jax.config.update("jax_enable_x64", True)
    jax.distributed.initialize(coordinator_address="localhost:{port}", num_processes=2, process_id=int(sys.argv[1]))
    import numpy as np
    import vbijax as vb
    sys.path.insert(0, {tests!r})
    from test_sweep import ROAD, SMALL, HC_VEHICLE
    assert jax.process_count() == 2 and len(jax.local_devices()) == 1
    d = np.load({inputs!r})
    vb.sweep(vb.Beam.uniform(**SMALL), vb.HalfCar(**HC_VEHICLE), d["factors"], speed=d["speeds"], dt=2e-3,
             road=ROAD, vehicle_params={{"body_mass": d["masses"]}}, chunk_size=3, store={store!r},
             saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration", "contact_force")),
             progress=False)
""")


@pytest.mark.slow
def test_two_processes_share_a_store_identical_to_one(setup, tmp_path):
    # A multi-host job in miniature: two processes joined by jax.distributed on this machine,
    # each running its share of the chunks (0, 2 and 1) into one store.
    import socket

    beam, veh, factors, speeds, masses = setup
    np.savez(tmp_path / "in.npz", factors=factors, speeds=speeds, masses=masses)
    with socket.socket() as sock:
        sock.bind(("localhost", 0))
        port = sock.getsockname()[1]
    script = _PROCESS.format(port=port, tests=str(Path(__file__).parent), inputs=str(tmp_path / "in.npz"),
                             store=str(tmp_path / "store"))
    procs = [subprocess.Popen([sys.executable, "-c", script, str(i)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    try:
        errors = [proc.communicate(timeout=300)[1] for proc in procs]
    finally:
        for proc in procs:  # one that failed leaves the other waiting at a barrier
            proc.kill()
    assert all(proc.returncode == 0 for proc in procs), "\n".join(errors)
    two = vb.load_sweep(tmp_path / "store")
    one = vb.sweep(beam, veh, factors, **_kw(setup))
    for name in ("vehicle_acceleration", "midspan_acceleration", "contact_force"):
        np.testing.assert_array_equal(two[name], one[name])  # the same program on the same device kind


@pytest.mark.slow
def test_an_equal_bridge_reuses_the_compiled_chunk_and_another_does_not(setup):
    # The bridge enters the chunk's program as constants (vbijax._sweep.Constant): equal values built
    # anew share one program, other values get their own.
    from vbijax._sweep import crossings

    beam, veh, factors = setup[:3]
    kw = dict(speed=10.0, dt=2e-3, chunk_size=2, progress=False, saveat=vb.SaveAt(channels=("contact_force",)))
    first = vb.sweep(beam, veh, factors[:2], **kw)
    before = crossings._cache_size()
    again = vb.sweep(vb.Beam.uniform(**SMALL), veh, factors[:2], **kw)
    assert crossings._cache_size() == before
    np.testing.assert_array_equal(again["contact_force"], first["contact_force"])
    vb.sweep(vb.Beam.uniform(**{**SMALL, "mass_per_length": 5700.0}), veh, factors[:2], **kw)
    assert crossings._cache_size() == before + 1


def test_bad_input(setup):
    beam, veh, factors, speeds, masses = setup
    kw = dict(dt=2e-3, progress=False)
    with pytest.raises(ValueError, match=r"speed: .*shape \(7,\)"):
        vb.sweep(beam, veh, factors, speed=speeds[:5], **kw)
    with pytest.raises(ValueError, match=r"vehicle_params\['body_mass'\]: .*shape \(7,\)"):
        vb.sweep(beam, veh, factors, vehicle_params={"body_mass": masses[:3]}, **kw)
    with pytest.raises(ValueError, match="chunk_size: must be an integer >= 1"):
        vb.sweep(beam, veh, factors, chunk_size=0, **kw)
    with pytest.raises(ValueError, match=r"stiffness_factors: must have shape \(n_scenarios, 12\)"):
        vb.sweep(beam, veh, factors[:, :5], **kw)
    with pytest.raises(ValueError, match="saveat.channels: unknown channel 'velocity'"):
        vb.sweep(beam, veh, factors, saveat=vb.SaveAt(channels=("velocity",)), **kw)
    with pytest.raises(ValueError, match="saveat.channels: a sweep stores channels"):
        vb.sweep(beam, veh, factors, saveat=vb.SaveAt(), **kw)
    with pytest.raises(ValueError, match=r"saveat.bridge_points: must lie in \[0, 21.3\] m"):
        vb.sweep(beam, veh, factors, saveat=vb.SaveAt(channels=("bridge_velocity",), bridge_points=(30.0,)), **kw)
    with pytest.raises(ValueError, match="vehicle_params: HalfCar has no field 'mass'"):
        vb.sweep(beam, veh, factors, vehicle_params={"mass": masses}, **kw)
    with pytest.raises(ValueError, match="HalfCar.body_mass"):
        vb.sweep(beam, veh, factors, vehicle_params={"body_mass": -masses}, **kw)
    with pytest.raises(ValueError, match=r"road: covers"):
        vb.sweep(beam, veh, factors, road=vb.RandomRoad("A", length=10.0), **kw)
    with pytest.raises(ValueError, match="saveat.acceleration: must be one of"):
        vb.SaveAt(channels=("vehicle_acceleration",), acceleration="HHT")
    with pytest.raises(ValueError, match="saveat.bridge_points: give positions"):
        vb.SaveAt(channels=("bridge_velocity",))


@pytest.mark.slow
def test_gradient_memory_is_bounded_by_checkpointing():
    # 10⁴ steps of the verification half car with all 99 modes: reverse-mode
    # temporaries from XLA's compiled memory analysis.
    beam = vb.Beam.uniform(**{**SMALL, "n_elements": 50})
    veh = vb.HalfCar(**HC_VEHICLE)

    def grad_temp_bytes(checkpoint_every):
        def loss(f):
            res = vb.simulate(beam.with_stiffness_factors(f), veh, speed=2.73, dt=1e-3, n_modes=None,
                              checkpoint_every=checkpoint_every)
            return jnp.sum(res.vehicle_acceleration**2)

        compiled = jax.jit(jax.grad(loss)).lower(jnp.ones(50)).compile()
        return compiled.memory_analysis().temp_size_in_bytes

    default, per_step, blocks, everything = (grad_temp_bytes(None), grad_temp_bytes(1), grad_temp_bytes(100),
                                             grad_temp_bytes(0))
    # Per step: one state per step (413 float64 = 3.3 kB, 33 MB for 10⁴ steps), each step's
    # intermediates recomputed; blocks of √n keep O(√n) states. The default is one of the two
    # (blocks where the loops run as single kernels, see vbijax._simulate.auto_checkpoint).
    assert default < 200e6 and per_step < 200e6
    assert default < everything / 2 and per_step < everything / 2
    assert blocks < everything / 10


# Decks: the same driver over vb.simulate of a grillage or a modal bridge.
FULL_CAR = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
                rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
                front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=2.0,
                rear_distance=2.0, track_width=1.5)
DECK_POINTS = vb.SaveAt(channels=("vehicle_acceleration", "bridge_acceleration", "contact_force"),
                        bridge_points=[(6.0, 1.5), (6.0, -1.5)])


def _small_deck():
    """Three girders 1.5 m apart over 12 m, six elements each, transverse members every 2 m."""
    return vb.Grillage.uniform(length=12.0, n_girders=3, girder_spacing=1.5, n_elements=6,
                               flexural_rigidity=5e9, torsional_rigidity=5e8, mass_per_length=4000.0,
                               torsional_inertia=500.0, cross_flexural_rigidity=1e9, cross_torsional_rigidity=1e8,
                               cross_spacing=2.0, damping_ratio=0.02)


@pytest.mark.slow
def test_deck_sweep_matches_simulate(tmp_path):
    deck, car = _small_deck(), vb.FullCar(**FULL_CAR)
    factors = np.ones((4, deck.stiffness_factors.size))
    factors[1, :3], factors[3, 6:9] = 0.7, 0.6  # the first girder's first half; the middle girder's
    road = vb.RandomRoad("A", length=40.0, start=-6.0, track_width=1.5)
    speeds, lanes = np.array([10.0, 12.0, 14.0, 11.0]), np.array([0.0, 0.75, -0.75, 0.3])
    out = vb.sweep(deck, car, factors, speed=speeds, dt=2e-3, road=road, lane_offset=lanes, saveat=DECK_POINTS,
                   chunk_size=2, progress=False)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    for i in range(4):
        res = vb.simulate(deck.with_stiffness_factors(factors[i]), car, speed=speeds[i], dt=2e-3,
                          road=road.sample(keys[i]), lane_offset=lanes[i], saveat=DECK_POINTS)
        n = int(out["n_samples"][i])
        for name in DECK_POINTS.channels:  # the same arithmetic up to the run length: round-off only
            ref = np.asarray(res[name])
            np.testing.assert_allclose(out[name][i, :n], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    np.testing.assert_array_equal(out["lane_offset"], lanes)
    np.testing.assert_array_equal(out["point_y"], [1.5, -1.5])

    # A modal bridge has no members: no factors, the scenarios are the speeds; in a store as in memory.
    modal = deck.to_modal_bridge()
    profile = road.sample(keys[0])
    stored = vb.sweep(modal, car, None, speed=speeds, dt=2e-3, road=profile, lane_offset=0.5,
                      saveat=DECK_POINTS, chunk_size=3, progress=False, store=tmp_path / "modal")
    res = vb.simulate(modal, car, speed=speeds[2], dt=2e-3, road=profile, lane_offset=0.5, saveat=DECK_POINTS)
    ref = np.asarray(res["vehicle_acceleration"])
    n = int(stored["n_samples"][2])
    np.testing.assert_allclose(stored["vehicle_acceleration"][2, :n], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    import xarray as xr

    plain = xr.open_zarr(tmp_path / "modal", consolidated=False, zarr_format=3)
    assert {"point_x", "point_y", "lane_offset"} <= set(plain.coords)
    np.testing.assert_array_equal(plain["point_x"], [6.0, 6.0])


def test_deck_sweep_bad_input(setup):
    deck, car = _small_deck(), vb.FullCar(**FULL_CAR)
    beam, veh, factors = setup[:3]
    ones = np.ones((3, deck.stiffness_factors.size))
    kw = dict(dt=2e-3, progress=False)
    with pytest.raises(ValueError, match=r"lane_offset: puts wheels at y = \[2.0, 0.5, 2.0, 0.5\] m \(scenario 1\), "
                                         r"off the deck's width \[-1.5, 1.5\] m"):
        vb.sweep(deck, car, ones, lane_offset=[0.0, 1.25, -0.5], **kw)
    with pytest.raises(ValueError, match=r"stiffness_factors: must have shape \(n_scenarios, 32\)"):
        vb.sweep(deck, car, ones[:, :12], **kw)
    with pytest.raises(ValueError, match="stiffness_factors: a ModalBridge has no members to damage; pass None"):
        vb.sweep(deck.to_modal_bridge(), car, ones, **kw)
    with pytest.raises(ValueError, match="stiffness_factors: without them, give at least one per-scenario input"):
        vb.sweep(deck, car, None, speed=10.0, **kw)
    with pytest.raises(ValueError, match="saveat.channels: midspan_\\* channels are a beam's"):
        vb.sweep(deck, car, ones, saveat=vb.SaveAt(channels=("midspan_acceleration",)), **kw)
    with pytest.raises(ValueError, match=r"saveat.bridge_points"):
        vb.sweep(deck, car, ones, saveat=vb.SaveAt(channels=("bridge_velocity",), bridge_points=[(6.0, 9.0)]), **kw)
    with pytest.raises(ValueError, match="lane_offset: a beam has no width; it takes only 0"):
        vb.sweep(beam, veh, factors, lane_offset=1.0, **kw)
    with pytest.raises(ValueError, match="beam: must be a vb.Beam, vb.Grillage or vb.ModalBridge, got str"):
        vb.sweep("deck", car, ones, **kw)
