"""Sweep stores at scale: 10⁵ scenarios in bounded memory, one scenario read without reading the store."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import vbijax as vb

# 10⁵ short crossings of a 4-element beam (101 samples): 243 MB of vehicle (2 DOFs) and midspan
# accelerations in the store. One process runs 8192 scenarios, then 10⁵, in chunks of 1024: the
# second runs the program the first compiled, so the growth of the peak RSS between them is the
# sweep's own memory, not the compiler's.
_SCALE = textwrap.dedent("""
    import json, os, resource, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import vbijax as vb
    beam = vb.Beam.uniform(length=10.0, E=2.0e11, I=0.01, mass_per_length=4000.0, n_elements=4)
    car = vb.QuarterCar(body_mass=4000.0, axle_mass=400.0, suspension_stiffness=4e5, tyre_stiffness=2e6,
                        suspension_damping=1e4)
    def run(n, store):
        factors = 1.0 - 0.3 * np.linspace(0.0, 1.0, n)[:, None] * np.array([0.0, 1.0, 0.0, 0.0])
        vb.sweep(beam, car, factors, speed=50.0, dt=2e-3, chunk_size=1024, store=store, progress=False,
                 saveat=vb.SaveAt(channels=("midspan_acceleration", "vehicle_acceleration")))
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out = {"small": run(8192, sys.argv[1] + "/small"), "big": run(100_000, sys.argv[1] + "/big")}
    ds = vb.load_sweep(sys.argv[1] + "/big")
    k = 100_000 - 12345
    def rchar():
        with open("/proc/self/io") as fh:
            return int(next(line for line in fh if line.startswith("rchar")).split()[1])
    before = rchar()
    one = ds["midspan_acceleration"][k].values
    out.update(read=rchar() - before, one=one.tolist(), factor=float(ds["stiffness_factors"][k, 1]))
    print(json.dumps(out))
""")


def _readable_io() -> bool:
    try:
        with open("/proc/self/io") as fh:
            return "rchar" in fh.read()
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not _readable_io(), reason="needs /proc/self/io (Linux I/O accounting) to count bytes read")
def test_hundred_thousand_scenarios_in_bounded_memory_and_read_lazily(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _SCALE, str(tmp_path)], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    # The result is 10⁵ × 101 × 3 × 8 B = 243 MB. The sweep holds a few chunks' outputs (1024
    # scenarios: 2.5 MB each; the one on the device, its copy, the scratch buffer, zarr's encoded
    # shard, and the allocator's slack around them) and the inputs (10⁵ × 4 factors, 3.2 MB, and
    # their hash's copies). Bound on the growth from 8192 to 10⁵ scenarios: 16 MiB + 3 copies of
    # the inputs + 12 chunks' outputs (56 MB; measured 28–30 MB). In a longer run it stays there:
    # 2·10⁵ and 4·10⁵ scenarios peaked where 2·10⁵ did (CHANGELOG).
    chunk_bytes = 1024 * 101 * 3 * 8
    growth = out["big"] - out["small"]
    assert growth < 16 * 2**20 + 3 * 100_000 * 4 * 8 + 12 * chunk_bytes, (growth, out["big"], out["small"])
    # Reading one scenario reads its inner chunk (≤ 1 MiB) and the shard index, not the 243 MB store.
    assert out["read"] < 2**20 + 64 * 2**10, out["read"]
    # ... and it is that scenario's crossing, as a plain simulate gives it.
    beam = vb.Beam.uniform(length=10.0, E=2.0e11, I=0.01, mass_per_length=4000.0, n_elements=4)
    car = vb.QuarterCar(body_mass=4000.0, axle_mass=400.0, suspension_stiffness=4e5, tyre_stiffness=2e6,
                        suspension_damping=1e4)
    f = out["factor"]
    res = vb.simulate(beam.with_stiffness_factors(np.array([1.0, f, 1.0, 1.0])), car, speed=50.0, dt=2e-3)
    ref = np.asarray(res.bridge_acceleration(5.0))
    np.testing.assert_allclose(out["one"], ref, rtol=0, atol=1e-9 * np.abs(ref).max())


@pytest.mark.slow
def test_store_layout_is_plain_zarr_and_xarray(tmp_path):
    import xarray as xr
    import zarr

    car = vb.QuarterCar(body_mass=4000.0, axle_mass=400.0, suspension_stiffness=4e5, tyre_stiffness=2e6)
    beam = vb.Beam.uniform(length=10.0, E=2.0e11, I=0.01, mass_per_length=4000.0, n_elements=4)
    factors = np.ones((5, 4))
    factors[:, 2] = np.linspace(0.6, 1.0, 5)
    kw = dict(speed=np.array([40.0, 45.0, 50.0, 55.0, 60.0]), dt=2e-3, chunk_size=2, progress=False,
              saveat=vb.SaveAt(channels=("vehicle_acceleration", "bridge_displacement"), bridge_points=(2.5, 5.0)))
    mem = vb.sweep(beam, car, factors, **kw)
    out = vb.sweep(beam, car, factors, **kw, store=tmp_path / "s", compression="blosc", attrs={"campaign": "A1"})
    assert isinstance(out, xr.Dataset) and isinstance(mem, xr.Dataset)
    assert out["vehicle_acceleration"].dims == ("scenario", "t", "dof")
    assert out["bridge_displacement"].dims == ("scenario", "t", "point")
    assert list(out["point"].values) == [2.5, 5.0] and list(out["dof"].values) == ["body", "axle"]
    assert out.attrs["campaign"] == "A1" and out.attrs["vbijax"]["format"] == "vbijax-sweep/2"
    # Compression changes the files, not the numbers; in memory and in the store agree exactly.
    for name in ("vehicle_acceleration", "bridge_displacement"):
        assert np.array_equal(out[name].values, mem[name].values, equal_nan=True), name
    np.testing.assert_array_equal(out["speed"], kw["speed"])
    np.testing.assert_array_equal(out["n_samples"], mem["n_samples"])
    # The slowest crossing is the longest; the others end in NaN after their own last sample.
    counts = out["n_samples"].values
    assert counts[0] == out.sizes["t"] and np.all(np.diff(counts) < 0)
    assert np.isnan(out["vehicle_acceleration"][4, counts[4]:]).all()
    assert not np.isnan(out["vehicle_acceleration"][4, :counts[4]]).any()
    # Sharded by the sweep's chunk (2 scenarios) with inner chunks that divide it.
    arr = zarr.open_group(tmp_path / "s", mode="r")["vehicle_acceleration"]
    assert arr.shards[0] == 2 and 2 % arr.chunks[0] == 0
    with pytest.raises(ValueError, match=r"compression: must be None or one of \('zstd', 'blosc'\), got 'lz4'"):
        vb.sweep(beam, car, factors, **kw, store=tmp_path / "t", compression="lz4")
    with pytest.raises(ValueError, match="compression, attrs: apply to a store"):
        vb.sweep(beam, car, factors, **kw, compression="zstd")
    with pytest.raises(ValueError, match="store: no vbijax sweep store at"):
        vb.load_sweep(tmp_path / "nothing")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x").write_text("x")
    with pytest.raises(ValueError, match="non-empty directory without a vbijax manifest"):
        vb.sweep(beam, car, factors, **kw, store=tmp_path / "junk")
    meta = json.loads((tmp_path / "s" / "zarr.json").read_text())
    assert meta["zarr_format"] == 3
