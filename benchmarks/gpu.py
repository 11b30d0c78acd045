"""Throughput on an accelerator (or any backend): float32 and float64, 10⁴–10⁵ crossings, the float32 error.

Verification half car (Locke) on the 21.3 m, 50-element beam, ξ = 3 %, class A road, Δt = 1 ms,
2 731 samples, random EI factors in [0.7, 1], the default basis; the vehicle and midspan
accelerations of every crossing kept. For each dtype and scenario count, a default ``vb.sweep``
(chunks of ``--chunk`` scenarios, in memory) is timed after one compiling chunk, and the float32
outputs of the first chunk are compared with float64's (max error over the peak, per channel).
Then the batched layout: one ``jax.jit(jax.vmap(vb.simulate))`` chunk with the backend's
default group (``vbijax._simulate.vmap_group``: the whole batch on an accelerator, groups of 16
on CPU) against groups of 16 and one group. Prints Markdown tables and the device.

Run: ``python benchmarks/gpu.py [--scenarios 10000 100000] [--chunk 8192]`` (about 15 s per 10⁴
crossings at 1000 crossings/s; on a 2-core CPU use ``--scenarios 2048 --chunk 256``).
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax import _simulate  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, _seed_road  # noqa: E402

CHANNELS = ("vehicle_acceleration", "midspan_acceleration")


def _sweep(beam, car, road, factors, dtype, chunk):
    out = vb.sweep(beam, car, factors, speed=10.0, dt=1e-3, road=road, dtype=dtype, chunk_size=chunk,
                   saveat=vb.SaveAt(channels=CHANNELS), progress=False)
    return {k: np.asarray(out[k]) for k in CHANNELS}


def throughput(beam, car, road, counts, chunk):
    """Rows ``(dtype, n, s, crossings/s)`` and the float32 error per channel on the first chunk."""
    rows, first = [], {}
    for dtype in ("float64", "float32"):
        factors = np.asarray(1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (max(counts), beam.n_elements)))
        first[dtype] = _sweep(beam, car, road, factors[:chunk], dtype, chunk)  # compiles
        for n in counts:
            t0 = time.perf_counter()
            _sweep(beam, car, road, factors[:n], dtype, chunk)
            s = time.perf_counter() - t0
            rows.append((dtype, n, s, n / s))
    errors = {k: float(np.max(np.abs(first["float32"][k] - first["float64"][k])) / np.max(np.abs(first["float64"][k])))
              for k in CHANNELS}
    return rows, errors


def layouts(beam, car, road, n, repeat=3):
    """Seconds per crossing of one ``jit(vmap(simulate))`` of ``n`` scenarios, by group size."""
    factors = 1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(2), (n, beam.n_elements))
    saveat = vb.SaveAt(channels=CHANNELS)
    rule, out = _simulate.vmap_group, {}
    for name, group in ((f"backend default ({jax.default_backend()})", rule()), ("groups of 16", 16),
                        ("one group", n)):
        _simulate.vmap_group = lambda g=group: g
        jax.clear_caches()  # the group size is read when simulate is traced
        try:
            run = jax.jit(jax.vmap(lambda f: vb.simulate(beam.with_stiffness_factors(f), car, speed=10.0, dt=1e-3,
                                                         road=road, saveat=saveat)))
            jax.block_until_ready(run(factors))
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                jax.block_until_ready(run(factors))
                times.append(time.perf_counter() - t0)
        finally:
            _simulate.vmap_group = rule
        out[name] = (group, min(times))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--chunk", type=int, default=8192, help="vb.sweep chunk size (scenarios per program call)")
    args = ap.parse_args(argv)
    beam, car = vb.Beam.uniform(**HALF_BEAM), vb.HalfCar(**HALF_VEHICLE)
    road = _seed_road(jax.random.PRNGKey(0))
    dev = jax.devices()[0]
    print(f"device: {dev.platform}, {dev.device_kind}, {len(jax.devices())} device(s); jax {jax.__version__}\n")
    rows, errors = throughput(beam, car, road, args.scenarios, args.chunk)
    print(f"`vb.sweep`, defaults, chunks of {args.chunk}:\n")
    print("| dtype | crossings | s | crossings/s |")
    print("|---|---|---|---|")
    for dtype, n, s, rate in rows:
        print(f"| {dtype} | {n} | {s:.2f} | {rate:.0f} |")
    print("\nfloat32 against float64, first chunk, max |error| / peak: "
          + ", ".join(f"{k} {e:.2e}" for k, e in errors.items()))
    n = min(args.chunk, min(args.scenarios))
    print(f"\nbatched layout, one `jax.jit(jax.vmap(vb.simulate))` of {n} scenarios, float64, best of 3:\n")
    print("| layout | group | crossings/s |")
    print("|---|---|---|")
    for name, (group, s) in layouts(beam, car, road, n).items():
        print(f"| {name} | {min(group, n)} | {n / s:.0f} |")


if __name__ == "__main__":
    main()
