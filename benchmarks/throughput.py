"""Throughput of vbijax on the verification half-car case (issue: damage-scenario sweeps).

Verification half car (Locke) on the 21.3 m, 50-element beam, ξ = 3 %, class A road,
Δt = 1 ms, 2 731 samples, float64, a batch of damage scenarios (random EI
factors in [0.7, 1]). Prints a Markdown table:

* crossings/s through ``jax.jit(jax.vmap(vb.simulate))`` and through ``vb.sweep``
  (with its default worker processes, one per core, and with ``workers=1``),
  with the defaults (``n_modes="auto"`` with the static correction) and with all modes;
* one warm crossing, first compile, gradient over the 50 factors / forward;
* the dense NumPy reference (``benchmarks/numpy_reference.py``) and the speed-up.

Run: ``python benchmarks/throughput.py [--batch 1024] [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax._sweep_pool import resolve_workers  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, _seed_road  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1024, help="damage scenarios per measurement")
    ap.add_argument("--chunk", type=int, default=256, help="vb.sweep chunk size")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="batch 128, one repeat, no NumPy reference")
    args = ap.parse_args(argv)
    if args.quick:
        args.batch, args.repeat = 128, 1
    beam = vb.Beam.uniform(**HALF_BEAM)
    veh = vb.HalfCar(**HALF_VEHICLE)
    road = _seed_road(jax.random.PRNGKey(0))
    factors = 1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (args.batch, beam.n_elements))
    rows = []

    def crossing(f, n_modes):
        # Midspan computed inside the time loop (bridge_points), as vb.sweep does: no modal histories kept.
        res = vb.simulate(beam.with_stiffness_factors(f), veh, speed=10.0, dt=1e-3, road=road, n_modes=n_modes,
                          saveat=vb.SaveAt(bridge_points=[HALF_BEAM["length"] / 2]))
        return res.vehicle_acceleration, res.bridge_acceleration_at_points[:, 0]

    n_free = int(beam.free_dofs.size)
    for n_modes in ("auto", None):
        label = (f"all {n_free} modes" if n_modes is None else
                 f"default: auto ({vb.auto_n_modes(beam, 1e-3)} modes, static correction)")
        t0 = time.perf_counter()
        single = jax.jit(lambda f: crossing(f, n_modes))
        jax.block_until_ready(single(factors[0]))
        compile_s = time.perf_counter() - t0
        warm = best_of(lambda: single(factors[1]), 5 * args.repeat)
        batched = jax.jit(jax.vmap(lambda f: crossing(f, n_modes)))
        jax.block_until_ready(batched(factors))
        t_vmap = best_of(lambda: batched(factors), args.repeat)
        kw = dict(speed=10.0, dt=1e-3, road=road, n_modes=n_modes, chunk_size=args.chunk, progress=False,
                  saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration")))
        t_sweep = {}
        for workers in ("auto", 1):  # the defaults (a worker process per core), then this process alone
            vb.sweep(beam, veh, np.asarray(factors), workers=workers, **kw)  # compile (and start the workers)
            t_sweep[workers] = best_of(lambda: vb.sweep(beam, veh, np.asarray(factors), workers=workers,
                                                        **kw)["vehicle_acceleration"], args.repeat)

        def loss(f):
            a, _ = crossing(f, n_modes)
            return jnp.sum(a[:, :2] ** 2)

        fwd = jax.jit(loss)
        grad = jax.jit(jax.grad(loss))
        jax.block_until_ready(fwd(factors[0]))
        jax.block_until_ready(grad(factors[0]))
        ratio = best_of(lambda: grad(factors[2]), 10 * args.repeat) / best_of(lambda: fwd(factors[2]), 10 * args.repeat)
        rows.append((label, args.batch / t_vmap, args.batch / t_sweep["auto"], args.batch / t_sweep[1], warm * 1e3,
                     compile_s, ratio))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"jax {jax.__version__} on {jax.devices()[0].platform}; batch {args.batch}, float64\n")
    n_workers = resolve_workers("auto", n_chunks=-(-args.batch // args.chunk), work=10**9, in_process_only=None)
    print(f"| bridge basis | vmap crossings/s | sweep crossings/s (defaults: {n_workers} worker processes) "
          "| sweep, workers=1 | warm crossing (ms) | first compile (s) | grad / forward |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.0f} | {r[2]:.0f} | {r[3]:.0f} | {r[4]:.1f} | {r[5]:.1f} | {r[6]:.2f} |")
    if not args.quick:
        from numpy_reference import time_numpy

        t_np = time_numpy(3)
        print(f"\nNumPy dense reference: {t_np:.2f} s per crossing ({1 / t_np:.2f} crossings/s); "
              f"speed-up: vmap {rows[0][1] * t_np:.0f}×, sweep {rows[0][2] * t_np:.0f}× (defaults), "
              f"{rows[0][3] * t_np:.0f}× (workers=1); "
              f"vmap {rows[1][1] * t_np:.0f}× (all modes)")


if __name__ == "__main__":
    main()
