"""Throughput of vbijax on a 3D deck: the issue's 5-girder, 30 m grillage with a full car.

Five girders 2 m apart, 30 elements each, transverse members every 3 m, ξ = 2 %; a full car
(the verification half car split over two wheels per axle, 2 m track) at 12 m/s in a lane 1 m off
the centre line, Δt = 1 ms, float64, a batch of damage scenarios (random EI factors in [0.7, 1]
per member), one class A two-track road (``vb.iso8608_tracks``, 2 m track) for the batch. Prints a
Markdown table of crossings/s through ``jax.jit(jax.vmap(vb.simulate))`` with a given basis
(default 30 modes, with the static correction) and with ``n_modes="auto"``, and one warm crossing,
and through ``vb.sweep`` with the given basis over four times the batch in chunks of the batch,
on one worker process per core and with ``workers=1`` (best of the repeats, after a compiling run).

Run: ``python benchmarks/deck_throughput.py [--batch 64] [--modes 30] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from throughput import best_of  # noqa: E402

FULL_CAR = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
                rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
                front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0,
                rear_distance=3.0, track_width=2.0)


def deck():
    return vb.Grillage.uniform(30.0, 5, 2.0, 30, 5e9, 5e8, 4000.0, 500.0, 1e9, 1e8, cross_spacing=3.0,
                               damping_ratio=0.02)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64, help="damage scenarios per measurement")
    ap.add_argument("--modes", type=int, default=30, help="modes of the truncated basis")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    g, car = deck(), vb.FullCar(**FULL_CAR)
    factors = 1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (args.batch, g.n_members))
    saveat = vb.SaveAt(channels=("vehicle_acceleration",))
    road = vb.iso8608_tracks(jax.random.PRNGKey(0), "A", length=80.0, start=-20.0, track_width=2.0)

    def crossing(f, n_modes):
        return vb.simulate(g.with_stiffness_factors(f), car, speed=12.0, dt=1e-3, road=road, lane_offset=1.0,
                           n_modes=n_modes, saveat=saveat)["vehicle_acceleration"]

    print(f"Machine: {platform.processor() or platform.machine()}, {jax.device_count()} {jax.default_backend()} "
          f"device(s), jax {jax.__version__}; deck {g.n_members} members, {g.free_dofs.size} modes")
    print("| basis | crossings/s (vmap, batch {}) | compile s | warm crossing ms |".format(args.batch))
    print("|---|---|---|---|")
    for label, n_modes in ((f"{args.modes} modes + static correction", args.modes), ('"auto"', "auto")):
        batched = jax.jit(jax.vmap(lambda f, n=n_modes: crossing(f, n)))
        t0 = time.perf_counter()
        jax.block_until_ready(batched(factors))
        compile_s = time.perf_counter() - t0
        rate = args.batch / best_of(lambda: batched(factors), args.repeat)
        one = jax.jit(lambda f, n=n_modes: crossing(f, n))
        jax.block_until_ready(one(factors[0]))
        warm = best_of(lambda: one(factors[0]), args.repeat)
        print(f"| {label} | {rate:.0f} | {compile_s:.1f} | {1e3 * warm:.1f} |")
    # Four chunks, so that the default workers (one per core) have two each.
    many = np.concatenate([np.asarray(factors)] * 4)
    # One worker per core, named (the default "auto" chooses the same here: 4 × 3000 crossing-steps
    # per scenario, each weighed 4 for 30 modes × 4 wheels, from about 90 scenarios on).
    for workers in (len(os.sched_getaffinity(0)), 1):
        def run(w=workers):
            return vb.sweep(g, car, many, speed=12.0, dt=1e-3, road=road, lane_offset=1.0, n_modes=args.modes,
                            saveat=saveat, chunk_size=args.batch, progress=False, workers=w)
        run()  # compiles (and starts the workers)
        sweep_rate = many.shape[0] / best_of(run, args.repeat)
        print(f"| {args.modes} modes + static correction, vb.sweep of {many.shape[0]} (chunks of {args.batch}, "
              f"workers={workers}) | {sweep_rate:.0f} | | |")
    n_auto = vb.simulate(g, car, speed=12.0, dt=1e-3, road=road, lane_offset=1.0).modal_displacement.shape[1]
    print(f'\n"auto" kept {n_auto} modes; {np.asarray(g.natural_frequencies())[args.modes - 1]:.0f} Hz is mode '
          f"{args.modes}.")


if __name__ == "__main__":
    main()
