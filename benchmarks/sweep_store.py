"""A sweep into its zarr store, end to end: no store, and a store without and with compression.

Verification half car (Locke) on the 21.3 m, 50-element beam, ξ = 3 %, a class A road
drawn per scenario, Δt = 1 ms, 2 731 samples, the default basis, a default ``vb.sweep``
(vehicle and midspan accelerations, chunks of 256). Each configuration runs the same
sweep (compiled once, before the timings) into a fresh store; prints a Markdown table
of seconds, crossings/s and store size, and the time to read one scenario back.

Run: ``python benchmarks/sweep_store.py [--scenarios 4096] [--repeat 2] [--workers auto]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE  # noqa: E402


def _size(path) -> int:
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(path) for f in files)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=4096)
    ap.add_argument("--repeat", type=int, default=2, help="alternating rounds over the configurations")
    ap.add_argument("--workers", default="auto", help='vb.sweep\'s workers: "auto" (default) or a count')
    args = ap.parse_args(argv)
    beam = vb.Beam.uniform(**HALF_BEAM)
    car = vb.HalfCar(**HALF_VEHICLE)
    road = vb.RandomRoad("A", length=36.0, start=-7.0)
    factors = np.asarray(1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (args.scenarios, beam.n_elements)))
    workers = args.workers if args.workers == "auto" else int(args.workers)
    kw = dict(speed=10.0, dt=1e-3, road=road, progress=False, workers=workers)
    vb.sweep(beam, car, factors, **kw)  # compiles the chunk's program (and starts the workers)
    configs = {"no store (in memory)": None, "store, no compression": "none", "store, zstd": "zstd",
               "store, blosc (shuffle + zstd)": "blosc"}
    times, sizes, reads = {k: [] for k in configs}, {}, {}
    root = tempfile.mkdtemp(prefix="vbijax-store-bench-")
    try:
        for _ in range(args.repeat):
            for name, comp in configs.items():
                store = None if comp is None else os.path.join(root, name.replace(" ", "_"))
                if store is not None:
                    shutil.rmtree(store, ignore_errors=True)
                t0 = time.perf_counter()
                out = vb.sweep(beam, car, factors, **kw, store=store,
                               compression=None if comp in (None, "none") else comp)
                if store is None:
                    np.asarray(out["vehicle_acceleration"]).sum()  # the in-memory result, touched
                times[name].append(time.perf_counter() - t0)
                if store is not None:
                    sizes[name] = _size(store)
                    t0 = time.perf_counter()
                    vb.load_sweep(store)["vehicle_acceleration"][args.scenarios // 2].values
                    reads[name] = time.perf_counter() - t0
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"{args.scenarios} crossings, best of {args.repeat} alternating rounds; "
          f"{jax.devices()[0].device_kind}, {os.cpu_count()} cores, workers={args.workers}\n")
    print("| configuration | s | crossings/s | store MB | open + read one scenario, ms |")
    print("|---|---|---|---|---|")
    for name in configs:
        best = min(times[name])
        size = f"{sizes[name] / 1e6:.0f}" if name in sizes else "–"
        read = f"{1e3 * reads[name]:.1f}" if name in reads else "–"
        print(f"| {name} | {best:.2f} | {args.scenarios / best:.0f} | {size} | {read} |")


if __name__ == "__main__":
    main()
