"""vb.sweep on worker processes: the numbers of an in-process sweep, resumable stores, failures, bad input."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import vbijax as vb
from vbijax import _sweep_pool
from conftest import HC_VEHICLE

SMALL = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=12, damping_ratio=0.03)
ROAD = vb.RandomRoad("A", length=50.0, start=-7.0)
CHANNELS = ("vehicle_acceleration", "midspan_acceleration", "contact_force")


def _case(n=9):
    beam = vb.Beam.uniform(**SMALL)
    veh = vb.HalfCar(**HC_VEHICLE)
    factors = np.asarray(1 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (n, 12)))
    kw = dict(speed=np.linspace(8.0, 12.0, n), dt=2e-3, road=ROAD, chunk_size=2, progress=False,
              saveat=vb.SaveAt(channels=CHANNELS))
    return beam, veh, factors, kw


@pytest.fixture
def fresh_pool():
    vb.shutdown_workers()
    yield
    vb.shutdown_workers()


@pytest.mark.slow
def test_auto_weighs_the_work_by_the_basis_and_the_contacts(monkeypatch):
    # The sweep tells "auto" its crossing-steps weighed by modes × contacts (here 12 modes, 2 axles:
    # weight 1 against the reference; the whole basis of the 12-element beam, 24 modes: 1.6).
    beam, veh, factors, kw = _case(n=4)
    seen = []
    real = _sweep_pool.resolve_workers
    monkeypatch.setattr(_sweep_pool, "resolve_workers", lambda w, **k: seen.append(k["work"]) or real(1, **k))
    samples = vb.sweep(beam, veh, factors, n_modes=12, workers="auto", **kw)["vehicle_acceleration"].shape[1]
    steps = samples - 1  # the record holds the start and every step
    vb.sweep(beam, veh, factors, n_modes=None, workers="auto", **kw)
    assert seen[0] == 4 * steps and seen[1] == pytest.approx(4 * steps * 24 * 2 / 30)


@pytest.mark.slow
def test_workers_give_the_in_process_numbers(fresh_pool):
    beam, veh, factors, kw = _case()
    here = vb.sweep(beam, veh, factors, workers=1, **kw)
    there = vb.sweep(beam, veh, factors, workers=2, **kw)
    pids = [w.process.pid for w in _sweep_pool._POOL]
    again = vb.sweep(beam, veh, factors[:5], workers=2, **kw | {"speed": kw["speed"][:5]})
    assert [w.process.pid for w in _sweep_pool._POOL] == pids  # the pool is kept between sweeps
    for name in CHANNELS:
        ref = here[name].values
        # The same compiled program on another core: equal up to round-off (bit-equal where XLA
        # partitions no reduction by thread count, as measured on the benchmark machines).
        scale = np.nanmax(np.abs(ref))
        assert np.array_equal(np.isnan(there[name].values), np.isnan(ref)), name
        np.testing.assert_allclose(there[name].values, ref, rtol=0, atol=1e-12 * scale, err_msg=name)
        np.testing.assert_allclose(again[name].values, ref[:5], rtol=0, atol=1e-12 * scale, err_msg=name)
    np.testing.assert_array_equal(there["n_samples"], here["n_samples"])


def test_auto_runs_small_sweeps_here_and_large_ones_on_every_core(monkeypatch):
    monkeypatch.delenv("VBIJAX_SWEEP_WORKERS")
    monkeypatch.setattr(_sweep_pool, "available_cpus", lambda: [0, 1])
    resolve = _sweep_pool.resolve_workers
    assert resolve("auto", n_chunks=4, work=10**7, in_process_only=None) == 2
    assert resolve("auto", n_chunks=3, work=10**7, in_process_only=None) == 1  # < 2 chunks per worker
    assert resolve("auto", n_chunks=40, work=10**5, in_process_only=None) == 1  # under the start-up cost
    assert resolve("auto", n_chunks=40, work=10**7, in_process_only="it runs on the gpu backend") == 1
    assert resolve(3, n_chunks=2, work=1, in_process_only=None) == 2  # never more workers than chunks
    # A step weighs its modes × contacts against the benchmark half car's 15 × 2, never less than one.
    assert _sweep_pool.step_work(15, 2) == 1.0 and _sweep_pool.step_work(4, 1) == 1.0
    assert _sweep_pool.step_work(30, 4) == 4.0
    deck_sweep = 128 * 3000  # crossing-steps of the deck benchmark's sweep: 0.38·10⁶, 1.5·10⁶ weighed
    assert resolve("auto", n_chunks=4, work=deck_sweep, in_process_only=None) == 1
    assert resolve("auto", n_chunks=4, work=deck_sweep * _sweep_pool.step_work(30, 4), in_process_only=None) == 2
    monkeypatch.setenv("VBIJAX_SWEEP_WORKERS", "1")
    assert resolve("auto", n_chunks=40, work=10**7, in_process_only=None) == 1
    monkeypatch.setenv("VBIJAX_SWEEP_WORKERS", "two")
    with pytest.raises(ValueError, match="VBIJAX_SWEEP_WORKERS: must be an int >= 1, got 'two'"):
        resolve("auto", n_chunks=40, work=10**7, in_process_only=None)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "all", True])
def test_bad_worker_counts_are_refused_by_name(bad):
    beam, veh, factors, kw = _case(3)
    with pytest.raises(ValueError, match=r"workers: must be \"auto\" or an int >= 1"):
        vb.sweep(beam, veh, factors, workers=bad, **kw)


def test_workers_with_given_devices_are_refused():
    beam, veh, factors, kw = _case(3)
    with pytest.raises(ValueError, match=r"workers: 2 worker processes cannot run this sweep \(it is sharded "
                                         r"over several devices\)"):
        vb.sweep(beam, veh, factors, workers=2, devices=jax.local_devices(), **kw)


def _unimportable_contact(pickles: bool):
    """A contact law whose class a fresh interpreter cannot import, as one defined in a notebook: in a
    module that exists only in this process (``pickles``), or nowhere (it cannot even be pickled)."""
    import dataclasses
    import types

    name = "vbijax_test_notebook" if pickles else "vbijax_test_nowhere"
    cls = type("NotebookContact", (vb.LinearContact,), {"__module__": name})
    cls = jax.tree_util.register_dataclass(dataclasses.dataclass(frozen=True)(cls), data_fields=[], meta_fields=[])
    if pickles:
        module = types.ModuleType(name)
        module.NotebookContact = cls
        sys.modules[name] = module
    return cls()


@pytest.mark.slow
@pytest.mark.parametrize("pickles", [True, False])
def test_inputs_a_worker_cannot_take_run_here_with_a_warning(monkeypatch, fresh_pool, pickles):
    beam, veh, factors, kw = _case()  # five chunks: two or more for each of two workers
    contact = _unimportable_contact(pickles)
    monkeypatch.setenv("VBIJAX_SWEEP_WORKERS", "2")
    monkeypatch.setattr(_sweep_pool, "AUTO_MIN_WORK", 0)
    with pytest.warns(RuntimeWarning, match="running in this process, since its worker processes cannot take"):
        out = vb.sweep(beam, veh, factors, contact=contact, **kw)
    ref = vb.sweep(beam, veh, factors, workers=1, **kw)
    np.testing.assert_array_equal(out["contact_force"], ref["contact_force"])
    with pytest.raises(_sweep_pool.SetupError, match="No module named" if pickles else "cannot be pickled"):
        vb.sweep(beam, veh, factors, contact=contact, workers=2, **kw)


_KILLED = textwrap.dedent("""
    import os, signal, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import vbijax as vb
    from vbijax import _sweep_pool, _sweep_store
    sys.path.insert(0, {tests!r})
    from test_sweep_workers import _case
    beam, veh, factors, kw = _case()
    real = _sweep_store.chunk_writer
    def chunk_writer(group):
        write = real(group)
        written = []
        def killing(i, lo, arrays):
            if len(written) == 2:  # two chunks in the store: killed while the workers hold more
                print(" ".join(str(w.process.pid) for w in _sweep_pool._POOL), flush=True)
                os.kill(os.getpid(), signal.SIGKILL)
            written.append(i)
            return write(i, lo, arrays)
        return killing
    _sweep_store.chunk_writer = chunk_writer
    vb.sweep(beam, veh, factors, workers=2, store={store!r}, **kw)
""")


def _gone(pid: int, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        try:  # an exited worker not yet reaped (a zombie) still answers signal 0
            with open(f"/proc/{pid}/stat") as f:
                if f.read().split(")")[-1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_a_killed_worker_sweep_resumes_bit_identical_and_its_workers_end(tmp_path, fresh_pool):
    store = tmp_path / "store"
    script = _KILLED.format(tests=str(Path(__file__).parent), store=str(store))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    for pid in map(int, proc.stdout.split()):
        assert _gone(pid, 60), f"worker {pid} outlived its killed sweep"
    import zarr

    assert sum(zarr.open_group(store, mode="r")["chunk_done"][...]) == 2
    beam, veh, factors, kw = _case()
    resumed = vb.sweep(beam, veh, factors, workers=2, store=store, **kw)
    fresh = vb.sweep(beam, veh, factors, workers=2, **kw)
    for name in CHANNELS:
        assert np.array_equal(resumed[name], fresh[name], equal_nan=True), name
    # A worker that died between sweeps is replaced by the next one.
    _sweep_pool._POOL[0].process.kill()
    _sweep_pool._POOL[0].process.wait()
    again = vb.sweep(beam, veh, factors, workers=2, **kw)
    assert np.array_equal(again["contact_force"], fresh["contact_force"], equal_nan=True)
